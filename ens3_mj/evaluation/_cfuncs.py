"""numpy's C functions without the __array_function__ dispatch, shared by the engine and its
step orders: np.dot's is a third of a per-network call; np.concatenate's dispatcher walks the
64 ray views of a concatenation in Python."""

import numpy as np

_dot = getattr(np.dot, "_implementation", np.dot)
_concat = getattr(np.concatenate, "_implementation", np.concatenate)
