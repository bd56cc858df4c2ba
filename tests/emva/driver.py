"""Run the EMVA 1288 reference implementation (emva1288 1.0.2) on a dataset; print one JSON object.

Runs in the separate environment .venv-emva/ (emva1288 1.0.2 needs NumPy < 2), never in .venv/:

    .venv-emva/bin/python tests/emva/driver.py DESCRIPTOR_PATH [--all]

stdout carries exactly one JSON object (NaN/inf are written as null); anything the library logs or
warns goes to stderr. `--all` adds every scalar result of `Results1288` under "all", by its own name.
Units and the descriptor format: tests/emva/README.md.
"""

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import tempfile
import time

os.environ["MPLBACKEND"] = "Agg"  # emva1288.process imports matplotlib (plotting); never open a window
os.environ.setdefault("MPLCONFIGDIR", os.path.join(tempfile.gettempdir(), "camarray-emva-mpl"))


def _num(v):
    """A JSON-safe float (None for NaN, inf, or a missing value)."""
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _get(res, name):
    """A Results1288 attribute (property or method), None when it raises."""
    try:
        v = getattr(res, name)
        return v() if callable(v) else v
    except Exception as exc:  # one failing figure must not lose the others
        print(f"emva driver: {name} failed: {exc!r}", file=sys.stderr)
        return None


def run(descriptor, want_all=False):
    import emva1288
    import numpy as np
    from emva1288.process import (
        Data1288,
        LoadImageData,
        ParseEmvaDescriptorFile,
        Results1288,
        routines,
    )

    quiet = logging.WARNING
    t0 = time.perf_counter()
    parser = ParseEmvaDescriptorFile(os.path.abspath(descriptor), loglevel=quiet)
    loader = LoadImageData(parser.images, loglevel=quiet)
    data = Data1288(loader.data, loglevel=quiet)
    res = Results1288(data.data, loglevel=quiet)
    g = lambda name: _num(_get(res, name))  # noqa: E731

    temporal, spatial = res.temporal, res.spatial
    i_sat = int(res.index_u_ysat)
    out = {
        # sensitivity (photon transfer)
        "K_DN_per_e": g("K"),
        "inverse_K_e_per_DN": g("inverse_K"),
        "R_DN_per_p": g("R"),
        "QE_percent": g("QE"),
        "sigma_y_dark_DN": g("sigma_y_dark"),
        "sigma_d_e": g("sigma_d"),
        "u_p_min_p": g("u_p_min"),
        "u_e_min_e": g("u_e_min"),
        "saturation_capacity_p": g("u_p_sat"),
        "saturation_capacity_e": g("u_e_sat"),
        "saturation_mean_DN": _num(temporal["u_y"][i_sat] - temporal["u_ydark"][i_sat]),
        "SNR_max": g("SNR_max"),
        "SNR_max_dB": g("SNR_max_dB"),
        "DR": g("DR"),
        "DR_dB": g("DR_dB"),
        # linearity
        "LE_min_percent": g("LE_min"),
        "LE_max_percent": g("LE_max"),
        # dark current (slopes against exposure time; the library assumes the descriptor's times are in ns)
        "dark_current_e_per_s": g("u_I_mean"),
        "dark_current_DN_per_s": g("u_I_mean_DN"),
        "dark_current_var_e_per_s": g("u_I_var"),
        "dark_current_var_DN_per_s": g("u_I_var_DN"),
        # spatial nonuniformity (from the one spatial stack: L dark + L bright images at one exposure)
        "DSNU_e": g("DSNU1288"),
        "DSNU_DN": g("DSNU1288_DN"),
        "DSNU_row_e": g("DSNU1288_row"),
        "DSNU_col_e": g("DSNU1288_col"),
        "DSNU_pixel_e": g("DSNU1288_pixel"),
        "PRNU_percent": g("PRNU1288"),
        "PRNU_row_percent": g("PRNU1288_row"),
        "PRNU_col_percent": g("PRNU1288_col"),
        "PRNU_pixel_percent": g("PRNU1288_pixel"),
        # bookkeeping: what the fits used
        "info": {
            "emva1288_version": emva1288.__version__,
            "numpy_version": np.__version__,
            "descriptor_version": parser.version,
            "bits": parser.format.get("bits"),
            "width": int(data.cols),
            "height": int(data.rows),
            "n_exposures": int(len(np.unique(temporal["texp"]))),
            "n_bright_points": int(len(temporal["u_p"])),
            "index_u_ysat": i_sat,
            "index_sensitivity_max": int(res.index_sensitivity_max),
            "index_linearity_min": int(res.index_linearity_min),
            "index_linearity_max": int(res.index_linearity_max),
            "sigma_y_dark_clamped": bool(_get(res, "sigma_y_dark") is not None
                                         and abs(float(res.sigma_y_dark) ** 2 - 0.24) < 1e-12),
            "spatial_texp_ns": _num(spatial["texp"]),
            "spatial_u_p": _num(spatial["u_p"]),
            "spatial_L": int(spatial["L"]),
            "spatial_L_dark": int(spatial["L_dark"]),
            "seconds": None,
        },
    }
    if want_all:
        allres = {}
        for name in routines.cls_1288_info(Results1288):
            if name.startswith("histogram"):
                continue
            v = _get(res, name)
            if not isinstance(v, dict) and np.ndim(v) == 0:
                allres[name] = _num(v)
        out["all"] = allres
    out["info"]["seconds"] = round(time.perf_counter() - t0, 3)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("descriptor", help="EMVA 1288 descriptor file (image paths are relative to it)")
    ap.add_argument("--all", action="store_true", help="also output every scalar Results1288 value")
    args = ap.parse_args(argv)
    logging.basicConfig(stream=sys.stderr, level=logging.WARNING)
    # Whatever the library prints goes to stderr; stdout holds only the JSON.
    with contextlib.redirect_stdout(sys.stderr):
        import warnings

        warnings.simplefilter("default")  # shown once each, on stderr
        warnings.filterwarnings("ignore", category=ResourceWarning)  # the parser never closes its file
        out = run(args.descriptor, args.all)
    json.dump(out, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
