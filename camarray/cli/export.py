"""``camarray export``: a capture or a run in COLMAP's, nerfstudio's or the HCI light-field benchmark's format."""

from __future__ import annotations

from camarray.cli.options import check_writable

__all__ = ["add_parsers"]

FORMATS = ("colmap", "nerfstudio", "hci")  #: camarray.export.FORMATS (here too: --help stays fast)


def add_parsers(sub) -> dict:
    p = sub.add_parser("export", help="a capture or run's cameras and one frame, for COLMAP, nerfstudio or the "
                                      "HCI 4D light-field benchmark (host-side: calibrated; --truth: the rig's)")
    p.add_argument("dir", metavar="DIR", help="a capture with its host-side frames (camarray capture), a run or a "
                                              "dataset sample (samples/sNNNN)")
    p.add_argument("--format", required=True, choices=FORMATS, help="colmap (text model), nerfstudio "
                   "(transforms.json) or hci (grid rigs: views, gt_disp/gt_depth PFMs, parameters.cfg)")
    p.add_argument("--out", required=True, metavar="OUT", help="the export's directory")
    p.add_argument("--truth", action="store_true", help="the rig's true cameras and the rendered radiance "
                   "instead of the calibration and the streamed frames (marked so in export.json)")
    p.add_argument("--frame", type=int, default=0, help="which frame of every camera (default %(default)s)")
    p.add_argument("--capture", default=None, help="the host-side capture to use, when DIR holds several (a "
                   "sub-directory, e.g. capture of a dataset sample)")
    return {"export": _export}


def _export(args) -> int:
    from camarray.export import export  # noqa: PLC0415

    check_writable(args.out)
    record = export(args.dir, args.format, args.out, args.truth, args.frame, args.capture)
    print(f"camarray: exported {len(record['files'])} files ({args.format}, cameras from "
          f"{record['cameras_from'].split(':')[0]}) to {args.out}/ (provenance: {args.out}/export.json)")
    return 0
