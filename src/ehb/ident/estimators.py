"""Least-squares estimators: batch LS, RLS and forgetting-factor RLS (eqs 15-16).

They live in :mod:`ehb.rls`, below both identification and the self-tuning GPC;
they are re-exported here so that ``from ehb.ident.estimators import RLS`` keeps
working.
"""

from ehb.rls import FFRLS, RLS, arx_regressors, batch_ls, stack_records

__all__ = ["FFRLS", "RLS", "arx_regressors", "batch_ls", "stack_records"]
