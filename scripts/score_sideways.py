"""Score the sideways rounds: per preset and method, medians and the targets.

``frac_within_5mrad`` counts rotation only; ``frac_within_5mrad_10cm`` also needs the centre within 10 cm;
``ok_gross`` counts the ``ok`` frames more than 0.1 rad or 1 m off (a wrong answer reported as right)."""
import sys, pandas as pd, numpy as np
from rspose.stages.artifacts import ESTIMATED
pd.set_option("display.width", 250)
root = sys.argv[1]
import glob, os
rows = []
for d in sorted(glob.glob(f"{root}/*/frames.csv")):
    name = d.split("/")[-2]
    f = pd.read_csv(d)
    f["speed_err_kmh"] = (f.speed_est_kmh - f.speed_gt_kmh).abs()
    for m, g in f.groupby("method", sort=False):
        ok = g[g.status == "ok"]
        est = g[g.status.isin(ESTIMATED)]
        within5 = (ok.dtheta_rad <= 5 * ok.crb_dtheta_rad) & (ok.dt_m <= 5 * ok.crb_dt_m)
        rows.append(dict(preset=name, method=m, n=len(g), ok=len(ok), ill=int((g.status == "ill_conditioned").sum()),
                         impl=int((g.status == "implausible").sum()), fail=len(g) - len(est),
                         med_rot_mrad=1e3 * ok.dtheta_rad.median(), med_ctr_cm=100 * ok.dt_m.median(),
                         med_speed_kmh=ok.speed_err_kmh.median(),
                         frac_within_5mrad=(g.dtheta_rad < 5e-3).sum() / len(g),
                         frac_within_5mrad_10cm=((g.dtheta_rad < 5e-3) & (g.dt_m < 0.1)).sum() / len(g),
                         ok_gross=int(((ok.dtheta_rad > 0.1) | (ok.dt_m > 1.0)).sum()),
                         ok_not_within_5x_bound=int((~within5).sum()),
                         ok_above_250kmh=int((ok.speed_est_kmh > 250).sum()),
                         max_ok_rot_mrad=1e3 * ok.dtheta_rad.max() if len(ok) else np.nan,
                         med_ratio_rot=(ok.dtheta_rad / ok.crb_dtheta_rad).median()))
t = pd.DataFrame(rows)
print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
if len(sys.argv) > 2:
    t.to_csv(sys.argv[2], index=False, float_format="%.6g")
