"""`kfdqn bench`: many training runs (algorithms × seeds) and the paper's figures over
them. `plan` decides the runs, `worker` executes one, `backends` run them (local
processes or Ray), `collect` and `report` turn run dirs into results.md/json and plots,
`runner.run_bench` ties it together."""
