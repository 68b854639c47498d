# Sourced by the benchmark scripts: the kfdqn command to call, as the array KFDQN.
# The installed console script when there is one, else the package from this checkout.
if [ -x .venv/bin/kfdqn ]; then
  KFDQN=(.venv/bin/kfdqn)
elif command -v kfdqn >/dev/null 2>&1; then
  KFDQN=(kfdqn)
else
  PY="${PYTHON:-.venv/bin/python}"
  [ -x "$PY" ] || PY=python3
  KFDQN=("$PY" -c "import sys; from kfdqn.cli.app import run; sys.argv[0] = 'kfdqn'; run()")
fi
