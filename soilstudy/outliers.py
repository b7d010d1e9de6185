"""The outlier rule of the Mohr-Coulomb envelope and of the response surfaces: a run (a test) is named
where its externally studentised residual is beyond OUTLIER_T and its Bonferroni p over the runs is
below OUTLIER_P. statsmodels gives both (``get_influence``, ``outlier_test``)."""

from __future__ import annotations

import numpy as np

OUTLIER_T = 3.0  # externally studentised residual above which a test is named as an outlier ...
OUTLIER_P = 0.05  # ... if its Bonferroni p-value over the tests is also below this: with 4 tests the fit without
# one has a single degree of freedom, and |t| > 3 happens on one clean envelope in five


def outliers(res, sst: float) -> list[tuple[int, float, float]]:
    """(row, externally studentised residual, Bonferroni p) of each outlier of the OLS result ``res`` whose
    total sum of squares is ``sst``. A run whose removal leaves the others without scatter (on a line to
    rounding, as readings to the kPa can) has nothing to be judged against: its residual is +/-inf, or a
    rounding error over another; a run of leverage 1 has none."""
    with np.errstate(divide="ignore", invalid="ignore"):
        infl = res.get_influence()
        t_ext, s2_without = infl.resid_studentized_external, infl.sigma2_not_obsi
        p_bonf = np.asarray(res.outlier_test(method="bonf"))[:, 2]  # t on n - p - 1 df, times n
    judged = np.isfinite(t_ext) & (s2_without > 1e-12 * sst / max(len(t_ext) - 1, 1))
    return [(int(i), float(t_ext[i]), float(p_bonf[i]))
            for i in np.flatnonzero(judged & (np.abs(t_ext) > OUTLIER_T) & (p_bonf < OUTLIER_P))]
