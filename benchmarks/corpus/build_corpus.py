"""Build benchmarks/corpus/: the real models of the accuracy corpus, normalised, with a
ground where they stand on one, and the manifest corpus.json (sources, licences,
cameras, radii, the tuning / held-out split).

    python benchmarks/corpus/build_corpus.py MIRRORS_DIR

MIRRORS_DIR holds bare git copies of the source repositories, one per folder named
owner+name/repo (what a `git clone --bare` of each gives once renamed): the files are
read at the commits recorded below, so a rebuild gives the same meshes.  The benchmark
and the tests read only the committed .ply files and corpus.json; this script is how
they were made.

Every model is turned so that +y is up, centred over the origin, scaled to a bounding
radius (half its box diagonal) of 1 and set on y = 0; models that stand on something
get a square ground of half-side GROUND_HALF at y = 0.  Composed scenes (a room, two
piles of clutter) place several of the listed models by fixed transforms.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
GROUND_HALF = 3.0  # ground half-side, in bounding radii: beyond the farthest AO radius seen from any camera

TRIMESH = ("mikedh/trimesh", "a513c0e2cfa6dfbd3121a6dfd8ceb002b9ef55d8", "MIT (the trimesh repository's licence)")
ODED = ("odedstein/meshes", "835213277571d625722d25880c9c3010c6f45a5a", None)
CC_BY_4 = "CC-BY-4.0"
CC_BY_3 = "CC-BY-3.0"
STANFORD = "Stanford 3D Scanning Repository terms: free redistribution, research use, credit, no commercial use"

#: Source parts: key -> (collection, path, author, licence, up axis of the file).
PARTS = {
    "bunny": (ODED, "objects/bunny/bunny.obj", "Stanford 3D Scanning Repository (remeshed by O. Stein)", STANFORD, "y"),
    "demosthenes": (ODED, "objects/demosthenes/demosthenes-low-res.obj", "ryanfb", CC_BY_4, "y"),
    "nefertiti": (
        ODED,
        "objects/nefertiti/nefertiti-lowres.obj",
        "Nora Al-Badri and Jan Nikolai Nelles (scan)",
        "public domain",
        "y",
    ),
    "armadillo": (
        ODED,
        "objects/armadillo/armadillo.obj",
        "Stanford 3D Scanning Repository (remeshed by O. Stein)",
        STANFORD,
        "y",
    ),
    "wingnut": (ODED, "objects/wingnut/wingnut.obj", "Oded Stein, Eitan Grinspun, Keenan Crane", CC_BY_4, "z"),
    "scorpion": (
        ODED,
        "objects/scorpion/scorpion_low_resolution.obj",
        "YahooJAPAN (remeshed by O. Stein)",
        CC_BY_3,
        "y",
    ),
    "boat": (ODED, "objects/boat/boat.obj", "Oded Stein, Eitan Grinspun, Keenan Crane", CC_BY_4, "y"),
    "plane": (ODED, "objects/plane/plane.obj", "YahooJAPAN (remeshed by O. Stein)", CC_BY_3, "z"),
    "tower": (
        ODED,
        "objects/tower/tower_holes.obj",
        "jansentee3d (remeshed by O. Stein)",
        "CC-BY-NC-3.0",
        "y",
    ),
    "skull": (ODED, "objects/skull/skull_low_resolution.obj", "YahooJAPAN (remeshed by O. Stein)", CC_BY_3, "y"),
    "goathead": (ODED, "objects/goathead/goathead.obj", "hugoelec (remeshed by O. Stein)", CC_BY_3, "y"),
    "human": (ODED, "objects/human/human_man.obj", "Max Planck Society (SMPL)", CC_BY_4, "y"),
    "koala": (ODED, "objects/koala/koala_low_resolution.obj", "YahooJAPAN (remeshed by O. Stein)", CC_BY_3, "z"),
    "hand": (ODED, "objects/hand/hand_closed.obj", "Max Planck Society (SMPL), adapted by O. Stein", CC_BY_4, "y"),
    "fish": (ODED, "objects/fish/fish_low_resolution.obj", "Keenan Crane", "public domain", "y"),
    "penguin": (ODED, "objects/penguin/penguin.obj", "Oded Stein", CC_BY_4, "y"),
    "featuretype": (TRIMESH, "models/featuretype.STL", "trimesh authors", None, "z"),
    "adis16480": (TRIMESH, "models/ADIS16480.STL", "trimesh authors", None, "y"),
    "plate_holes": (TRIMESH, "models/plate_holes.STL", "trimesh authors", None, "z"),
    "cycloidal": (TRIMESH, "models/cycloidal.ply", "trimesh authors", None, "z"),
    "idler_riser": (TRIMESH, "models/idler_riser.STL", "trimesh authors", None, "z"),
    "angle_block": (TRIMESH, "models/angle_block.STL", "trimesh authors", None, "y"),
    "octagonal_pocket": (TRIMESH, "models/octagonal_pocket.stl", "trimesh authors", None, "z"),
    "lamp": (TRIMESH, "models/chair_model.obj", "trimesh authors", None, "y"),
    "milk_truck": (TRIMESH, "models/CesiumMilkTruck.glb", "Cesium (glTF-Sample-Models CesiumMilkTruck)", CC_BY_4, "y"),
}

#: The scenes: name -> (kind, split, parts with transforms, ground, radius, cameras).
#: A part is (key, scale, yaw degrees, (x, z) offset) in the scene's own units before the
#: scene is normalised; radius: the AO radius in bounding radii; cameras: recipes (see cameras()).
SCENES = {
    # scans: statues, animals, faces
    "bunny": ("scan", "tuning", [("bunny", 1, 0, (0, 0))], True, 0.2, "object"),
    "demosthenes": ("scan", "tuning", [("demosthenes", 1, 0, (0, 0))], True, 0.15, "object"),
    "nefertiti": ("scan", "heldout", [("nefertiti", 1, 0, (0, 0))], True, 0.15, "object"),
    "armadillo": ("scan", "heldout", [("armadillo", 1, 180, (0, 0))], True, 0.2, "object"),
    # CAD and machined parts: holes, pockets, fillets
    "featuretype": ("cad", "tuning", [("featuretype", 1, 0, (0, 0))], True, 0.15, "object"),
    "adis16480": ("cad", "tuning", [("adis16480", 1, 0, (0, 0))], True, 0.15, "object"),
    "plate_holes": ("cad", "tuning", [("plate_holes", 1, 0, (0, 0))], True, 0.1, "object"),
    "cycloidal": ("cad", "heldout", [("cycloidal", 1, 0, (0, 0))], True, 0.15, "object"),
    "idler_riser": ("cad", "heldout", [("idler_riser", 1, 0, (0, 0))], True, 0.15, "object"),
    "wingnut": ("cad", "heldout", [("wingnut", 1, 0, (0, 0))], True, 0.2, "object"),
    # thin parts
    "lamp": ("thin", "tuning", [("lamp", 1, 0, (0, 0))], True, 0.15, "object"),
    "scorpion": ("thin", "heldout", [("scorpion", 1, 0, (0, 0))], True, 0.15, "object"),
    # vehicles
    "milk_truck": ("vehicle", "tuning", [("milk_truck", 1, 0, (0, 0))], True, 0.15, "object"),
    "boat": ("vehicle", "tuning", [("boat", 1, 0, (0, 0))], True, 0.15, "object"),
    "plane": ("vehicle", "heldout", [("plane", 1, 0, (0, 0))], True, 0.15, "object"),
    # rooms and buildings: a room of four walls, floor and ceiling with models in it;
    # a tower with windows
    "room": (
        "room",
        "tuning",
        [("human", 1.8, 20, (0.6, -0.3)), ("skull", 0.6, -30, (-1.2, -0.9)), ("goathead", 0.8, 140, (-1.0, 1.1))],
        "room",
        0.15,
        "room",
    ),
    "tower": ("room", "heldout", [("tower", 1, 0, (0, 0))], True, 0.15, "object"),
    # dense clutter: piles of parts close together
    "clutter_parts": (
        "clutter",
        "tuning",
        [
            ("angle_block", 0.5, 0, (0, 0)),
            ("angle_block", 0.45, 70, (0.55, 0.1)),
            ("octagonal_pocket", 0.6, 15, (-0.5, 0.45)),
            ("angle_block", 0.35, 200, (-0.45, -0.35)),
            ("octagonal_pocket", 0.5, 100, (0.3, -0.55)),
            ("angle_block", 0.3, 320, (0.1, 0.6)),
        ],
        True,
        0.15,
        "object",
    ),
    "clutter_toys": (
        "clutter",
        "heldout",
        [
            ("koala", 0.7, 0, (0, 0)),
            ("penguin", 0.5, 60, (0.55, 0.2)),
            ("fish", 0.45, 200, (-0.5, 0.4)),
            ("hand", 0.5, 110, (-0.3, -0.5)),
            ("penguin", 0.35, 300, (0.45, -0.45)),
        ],
        True,
        0.15,
        "object",
    ),
}

UP = {"y": np.eye(4), "z": trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0])}


def git_show(mirrors: Path, repo: str, commit: str, path: str) -> bytes:
    gd = mirrors / repo.replace("/", "+") / "repo"
    return subprocess.run(
        ["git", "--git-dir", str(gd), "show", f"{commit}:{path}"], check=True, capture_output=True
    ).stdout


def load_part(mirrors: Path, key: str) -> trimesh.Trimesh:
    """The part, +y up, centred over the origin, bounding radius 1, standing on y = 0."""
    (repo, commit, _), path, _, _, up = PARTS[key]
    data = git_show(mirrors, repo, commit, path)
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / Path(path).name
        f.write_bytes(data)
        mesh = trimesh.load(f, force="mesh", process=True)
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    mesh.apply_transform(UP[up])
    return normalised(mesh)


def normalised(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    lo, hi = mesh.bounds
    c = (lo + hi) / 2
    mesh.apply_translation([-c[0], -lo[1], -c[2]])
    mesh.apply_scale(1.0 / (np.linalg.norm(hi - lo) / 2))
    return mesh


def ground(half: float) -> trimesh.Trimesh:
    v = np.array([[-half, 0, -half], [half, 0, -half], [half, 0, half], [-half, 0, half]], float)
    return trimesh.Trimesh(v, [[0, 2, 1], [0, 3, 2]], process=False)  # faces up (+y)


def room_shell(half: float, height: float) -> trimesh.Trimesh:
    """Floor, ceiling and four walls of a box room, faces inwards."""
    box = trimesh.creation.box(extents=(2 * half, height, 2 * half))
    box.apply_translation((0, height / 2, 0))
    box.invert()
    return box


def build_scene(mirrors: Path, name: str) -> tuple[trimesh.Trimesh, dict]:
    kind, split, parts, has_ground, radius, recipe = SCENES[name]
    meshes = []
    for key, scale, yaw, (x, z) in parts:
        m = load_part(mirrors, key)
        m.apply_scale(scale)
        m.apply_transform(trimesh.transformations.rotation_matrix(math.radians(yaw), [0, 1, 0]))
        m.apply_translation((x, 0, z))
        meshes.append(m)
    obj = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    obj = normalised(obj)  # the objects: bounding radius 1, on y = 0
    extent = obj.extents.copy()
    if has_ground == "room":
        obj = trimesh.util.concatenate([obj, room_shell(1.6, 1.8)])
    elif has_ground:
        obj = trimesh.util.concatenate([obj, ground(GROUND_HALF)])
    return obj, dict(extent=extent, recipe=recipe, radius=radius)


def cameras(recipe: str, extent) -> list[dict]:
    """Close-up, framing and grazing cameras (eye, target, vertical fov), in the scene's units."""
    h = float(extent[1])
    c = [0.0, h / 2, 0.0]
    if recipe == "room":  # inside the room: looking into a corner, across the room, along the floor
        return [
            dict(name="closeup", eye=[0.9, 0.9, 1.2], target=[0.3, 0.6, -0.1], fov_y_deg=50.0),
            dict(name="framing", eye=[1.4, 1.5, 1.4], target=[-0.2, 0.4, -0.2], fov_y_deg=70.0),
            dict(name="grazing", eye=[1.45, 0.12, 1.3], target=[-0.5, 0.2, -0.6], fov_y_deg=60.0),
        ]

    def orbit(dist, az, el, target, fov):
        az, el = math.radians(az), math.radians(el)
        eye = [target[0] + dist * math.cos(el) * math.sin(az), target[1] + dist * math.sin(el),
               target[2] + dist * math.cos(el) * math.cos(az)]  # fmt: skip
        return dict(eye=[round(v, 4) for v in eye], target=[round(v, 4) for v in target], fov_y_deg=fov)

    return [
        dict(name="closeup", **orbit(1.25, 35, 20, [0.1, h * 0.6, 0.1], 40.0)),
        dict(name="framing", **orbit(2.6, 35, 25, c, 45.0)),
        dict(name="grazing", **orbit(2.6, 200, 6, [0.0, h * 0.3, 0.0], 45.0)),
    ]


def main(argv=None) -> int:
    mirrors = Path((argv or sys.argv[1:])[0])
    entries = []
    for name, (kind, split, parts, has_ground, _, _) in SCENES.items():
        mesh, info = build_scene(mirrors, name)
        out = HERE / f"{name}.ply"
        out.write_bytes(mesh.export(file_type="ply", encoding="binary"))
        sources = []
        for key in dict.fromkeys(p[0] for p in parts):
            (repo, commit, repo_licence), path, author, licence, up = PARTS[key]
            sources.append(
                dict(
                    part=key, repository=repo, commit=commit, path=path, author=author, licence=licence or repo_licence
                )
            )
        entries.append(
            dict(
                name=name,
                kind=kind,
                split=split,
                file=out.name,
                faces=int(len(mesh.faces)),
                ground="room shell" if has_ground == "room" else bool(has_ground),
                radius=info["radius"],
                cameras=cameras(info["recipe"], info["extent"]),
                sources=sources,
            )
        )
        print(f"{name:16s} {kind:8s} {split:8s} faces {len(mesh.faces):7d}  {out.stat().st_size / 1e6:.2f} MB")
    doc = dict(
        about="The accuracy corpus (benchmarks/corpus_accuracy.py): real models from public collections, normalised to "
        "a bounding radius of 1 (without the ground) standing on y = 0, +y up. radius: the AO radius in those units. "
        "split: 'tuning' (choices may be fitted on it) or 'heldout' (reported only). Made by build_corpus.py.",
        near=0.02,
        far=20.0,
        models=entries,
    )
    (HERE / "corpus.json").write_text(json.dumps(doc, indent=1) + "\n")
    total = sum((HERE / e["file"]).stat().st_size for e in entries)
    print(f"{len(entries)} scenes, {total / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
