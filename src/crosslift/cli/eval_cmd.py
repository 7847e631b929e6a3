"""``crosslift eval QUADS [--input MESH] [--json]``: quality measures of a quad mesh.

The plain output is a table whose last line is exactly ``sj_mean=<value> iv_pct=<value>`` (for
scripts that read only the last line); ``--json`` prints one JSON object instead. The measures
are defined in :mod:`crosslift.evaluate.quality`.
"""

from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser(
        "eval", help="quad-mesh quality: scaled Jacobian, irregular vertices, manifoldness, distance",
        description="Quality measures of a quad (or polygon) mesh. Irregular vertices: interior "
                    "valence != 4, boundary valence != 3 (corners of an open grid count as irregular).")
    p.add_argument("quads", metavar="QUADS", help="quad / polygon mesh (OBJ or OFF keep polygons; PLY, STL, glTF)")
    p.add_argument("--input", metavar="MESH", default=None,
                   help="the input triangle mesh: also report the distance of the quad vertices to it")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def run(args) -> int:
    from crosslift.evaluate.quality import quad_metrics
    from crosslift.io.polymesh import read_polygon_mesh
    from crosslift.mesh.load import load_mesh

    Vq, faces = read_polygon_mesh(args.quads)
    V_in = F_in = None
    if args.input is not None:
        # No repair: the distance needs the surface as the user gave it, and a mesh that the
        # pipeline would refuse (non-manifold) still has a well-defined surface.
        mesh = load_mesh(args.input, repair=False)
        V_in, F_in = mesh.V, mesh.F
    met = quad_metrics(Vq, faces, V_in, F_in)
    if args.json:
        d = met.to_dict()
        d["quads_file"] = args.quads
        d["input_file"] = args.input
        print(json.dumps(d, indent=2))
    else:
        print(f"quad mesh            {args.quads}")
        if args.input is not None:
            print(f"input mesh           {args.input}")
        if met.non_quads == met.faces:
            print("note                 the file has no quads: every face counts as a non-quad")
        print("\n".join(met.lines()))
    return 0
