"""Membership functions over batched tensors, and the reparametrisations that keep
learned parameters valid.

Triangles are stored as trapezoids (`triangle(a, b, c)` = `trapezoid(a, b, b, c)`), so
there are three evaluated kinds: gaussian, trapezoid, sigmoid. When membership
parameters are learned they are held unconstrained:

* gaussian sigma = softplus(raw) > 0;
* trapezoid breakpoints are `a` plus the cumulative sum of softplus increments, so
  they stay ordered. An increment that is zero in the file (a shoulder `a = b`, or the
  `b = c` of a triangle) is held at exactly zero, so a shoulder stays a shoulder and a
  triangle stays a triangle;
* sigmoid center and slope are free (the slope's sign says whether it rises or falls).
"""

from __future__ import annotations

import math

import torch


def softplus_inverse(value: float) -> float:
    """`y` with `softplus(y) = value` for `value > 0`, stable for large and small
    values (`log(expm1(v)) = v + log(1 - exp(-v))`)."""
    return value + math.log(-math.expm1(-value))


def gaussian(x_BS: torch.Tensor, center_S: torch.Tensor, neg_half_inv_var_S: torch.Tensor):
    """`exp(-0.5 ((x - c) / sigma)^2)`, with `-0.5 / sigma^2` precomputed."""
    return torch.exp((x_BS - center_S).square() * neg_half_inv_var_S)


def trapezoid(
    x_BS: torch.Tensor,
    a_S: torch.Tensor,
    inv_rise_S: torch.Tensor,
    rise_shoulder_S: torch.Tensor,
    d_S: torch.Tensor,
    inv_fall_S: torch.Tensor,
    fall_shoulder_S: torch.Tensor,
) -> torch.Tensor:
    """`clamp(min(rise, fall), 0, 1)` with `rise = (x - a) / (b - a)` and
    `fall = (d - x) / (d - c)`. A shoulder side has `inv = 0` and `shoulder = 1`, so
    that side is the constant 1 (no division by a zero width)."""
    rise_BS = torch.addcmul(rise_shoulder_S, x_BS - a_S, inv_rise_S)
    fall_BS = torch.addcmul(fall_shoulder_S, d_S - x_BS, inv_fall_S)
    return torch.minimum(rise_BS, fall_BS).clamp(0.0, 1.0)


def sigmoid(x_BS: torch.Tensor, center_S: torch.Tensor, slope_S: torch.Tensor):
    """`1 / (1 + exp(-slope (x - center)))`"""
    return torch.sigmoid((x_BS - center_S) * slope_S)


def trapezoid_side(width_S: torch.Tensor, has_side_S: torch.Tensor):
    """`(1 / width, 0)` for a sloped side, `(0, 1)` for a shoulder (width 0); the
    division never sees a zero, so gradients stay finite."""
    safe_S = torch.where(has_side_S, width_S, torch.ones_like(width_S))
    inv_S = torch.where(has_side_S, 1.0 / safe_S, torch.zeros_like(width_S))
    return inv_S, (~has_side_S).to(width_S.dtype)
