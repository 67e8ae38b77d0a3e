# Copyright 2026 The ib_abstraction_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Information measures of the paper, in nats.

X is a map cell with prior p(x), Y is "occupied" with p(y=1|x). Masses are joint
probabilities: ``mass`` is p(t), ``occupied`` is p(t, y=1) and ``free`` is p(t, y=0).
Every function is vectorised, and uses ``0 log 0 = 0`` exactly through
:func:`scipy.special.rel_entr`.
"""

import numpy as np
from scipy.special import rel_entr

__all__ = [
    'entropy',
    'mutual_information',
    'relevant_split_information',
    'xlogx',
]


def xlogx(mass: np.ndarray) -> np.ndarray:
    """
    Return ``m log m`` elementwise, 0 where m = 0.

    With it, dIx(t) = p(t) H(Pi) = xlogx(p(t)) - sum_i xlogx(p(t'_i)), eq. (nodeWiseDeltaX),
    which is exactly zero when one child holds all of p(t).

    Parameters
    ----------
    mass : ndarray
        Non-negative masses.

    Returns
    -------
    ndarray
        ``m log m``, same shape.

    """
    return rel_entr(mass, 1.0)


def entropy(prior: np.ndarray) -> float:
    """
    Return the Shannon entropy H(X) of a distribution.

    Parameters
    ----------
    prior : ndarray
        Probabilities p(x) of any shape, summing to one.

    Returns
    -------
    float
        ``-sum p log p`` in nats.

    """
    return float(-xlogx(prior).sum()) + 0.0


def mutual_information(occupied: np.ndarray, free: np.ndarray) -> float:
    """
    Return I(X;Y) for a binary Y from the joint masses of every cell.

    Parameters
    ----------
    occupied, free : ndarray
        p(x, y=1) and p(x, y=0) of every cell, same shape.

    Returns
    -------
    float
        ``sum_x p(x) KL(p(y|x), p(y))`` in nats.

    """
    mass = occupied + free
    total_occupied = occupied.sum()
    total_free = free.sum()
    total = total_occupied + total_free
    information = (rel_entr(occupied, mass * (total_occupied / total))
                   + rel_entr(free, mass * (total_free / total)))
    return float(information.sum())


def relevant_split_information(child_mass: np.ndarray, child_occupied: np.ndarray) -> np.ndarray:
    """
    Return dIy(t) = p(t) JS_Pi(p(y|t'_1), ..., p(y|t'_4)), eq. (nodeWiseDeltaY).

    The Jensen-Shannon divergence is summed as ``sum_i p(t'_i) KL(p(y|t'_i), p(y|t))``,
    a sum of non-negative terms, so that small gains keep their relative precision.

    Parameters
    ----------
    child_mass, child_occupied : ndarray
        p(t'_i) and p(t'_i, y=1), shape (4, n): the children of n nodes.

    Returns
    -------
    ndarray
        The gain of each of the n nodes, zero where p(t) = 0; rounding below zero is clipped.

    """
    child_free = np.maximum(child_mass - child_occupied, 0.0)
    mass = child_mass.sum(axis=0)
    divergence = sum(_split_term(joint, child_mass, mass)
                     for joint in (child_occupied, child_free))
    return np.maximum(divergence.sum(axis=0), 0.0)


def _split_term(joint: np.ndarray, child_mass: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """
    Return ``p(t'_i, y) log(p(y|t'_i) / p(y|t))`` for one y, 0 where p(t'_i, y) = 0.

    p(y|t) comes from the parent's own sum of ``joint``, not as 1 - p(other y|t), which
    cancels to 0 when nearly all of its mass has the other y; and the log takes a ratio of
    conditionals, which no product of small masses underflows (tiny focus weights).
    """
    with np.errstate(invalid='ignore', divide='ignore'):
        parent = np.where(mass > 0, joint.sum(axis=0) / mass, 0.0)
        ratio = (joint / child_mass) / parent
        return np.where(joint > 0, joint * np.log(ratio), 0.0)
