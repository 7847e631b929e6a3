"""``crosslift info MESH``: the validation report of a mesh."""

from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser("info", help="print the mesh report (counts, components, genus, repairs)")
    p.add_argument("mesh", help="mesh file (OBJ, OFF, PLY, STL, GLB/glTF)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    return p


def run(args) -> int:
    from crosslift.mesh.load import load_mesh
    from crosslift.mesh.report import mesh_report

    rep = mesh_report(load_mesh(args.mesh))
    if args.json:
        print(json.dumps(rep.__dict__, indent=2))
    else:
        print(f"mesh            {args.mesh}")
        print("\n".join(rep.lines()))
    return 0
