"""The lack-of-fit test: a least-squares model against one mean per replicated setting.

One test for the three places that ask whether a model's form holds: the Mohr-Coulomb line
over the normal stresses, a response surface over its design points (and blocks), and the
bond calibration's line over the bond strengths. The pure error is the residual of the
model of one mean per setting (statsmodels OLS on the settings' indicators); F and p are
statsmodels' ``compare_f_test`` of the model against it, as R's ``anova(model, cells)``
gives them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import statsmodels.api as sm

ROUNDING = 1e-12  # sums of squares below this share of the total are rounding, not error


@dataclass(frozen=True)
class LackOfFit:
    ss_lack_of_fit: float
    df_lack_of_fit: int
    ss_pure_error: float  # 0 when the replicates agree to rounding
    df_pure_error: int
    F: float  # inf when there is no pure error and the model misses the means; nan when it does not
    p: float
    significant: bool


def cells(settings) -> np.ndarray:
    """The setting (0, 1, ...) of each row of ``settings`` (an array or table; numbers are rounded to 9
    digits, so that coded levels computed two ways are one setting)."""
    table = pd.DataFrame(np.asarray(settings) if not isinstance(settings, pd.DataFrame) else settings)
    table = table.reset_index(drop=True).round(9)
    return table.groupby(list(table.columns), sort=False).ngroup().to_numpy()


def lack_of_fit(settings, y, model, alpha: float = 0.05) -> LackOfFit | None:
    """The lack-of-fit F test of ``model`` (a statsmodels OLS result on ``y``) against one mean per
    setting (``cells``); None when no setting is replicated or the model leaves no df for lack of fit."""
    y = np.asarray(y, float)
    cell = cells(settings)
    n_cells = int(cell.max()) + 1
    df_pe = len(y) - n_cells
    df_lof = int(round(model.df_resid)) - df_pe
    if df_pe <= 0 or df_lof <= 0:
        return None
    means = sm.OLS(y, np.eye(n_cells)[cell]).fit()
    tiny = ROUNDING * max(float(((y - y.mean()) ** 2).sum()), np.finfo(float).tiny)
    ss_pe = float(means.ssr) if means.ssr > tiny else 0.0
    ss_lof = max(float(model.ssr) - ss_pe, 0.0)
    if ss_pe > 0:
        F, p, _ = means.compare_f_test(model)
        F, p = max(float(F), 0.0), float(p)
    else:
        F, p = (np.inf, 0.0) if ss_lof > tiny else (np.nan, 1.0)
    return LackOfFit(ss_lof, df_lof, ss_pe, df_pe, F, p, bool(p < alpha))
