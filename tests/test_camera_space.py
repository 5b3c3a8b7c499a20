"""Camera-space smears (smear/camera.py): the motion the camera sees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.errors import InputError
from harness.procedural import load_builtin, two_bone_cylinder
from smear import Effects, Lines, Multiples, WeightOptions, smear_animation
from smear.camera import to_camera_space, transform_points


def _pan(T: int, step: np.ndarray, rot: float = 0.0) -> np.ndarray:
    """Camera-to-world matrices: translating by ``step`` per frame, turned ``rot`` radians
    about y (constant)."""
    c, s = np.cos(rot), np.sin(rot)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    M = np.tile(np.eye(4), (T, 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = np.arange(T)[:, None] * step
    return M


@pytest.mark.parametrize("method", ["secant", "ribbon"])
def test_a_still_object_under_a_panning_camera_smears_like_one_moving_the_other_way(
    method: str,
) -> None:
    base = two_bone_cylinder(n_vertices=800, n_frames=10)
    T = base.n_frames
    step = np.array([0.15, 0.0, 0.05])
    # still: every frame is frame 0 (skeleton too)
    sk = base.skeleton
    assert sk is not None
    hold = lambda a: np.repeat(a[:1], T, axis=0)  # noqa: E731
    still = dataclasses.replace(
        base,
        X=hold(base.X),
        skeleton=dataclasses.replace(sk, heads=hold(sk.heads), tails=hold(sk.tails), world=None),
    )
    moving = dataclasses.replace(
        still,
        X=still.X - np.arange(T)[:, None, None] * step,
        skeleton=dataclasses.replace(
            still.skeleton,
            heads=still.skeleton.heads - np.arange(T)[:, None, None] * step,
            tails=still.skeleton.tails - np.arange(T)[:, None, None] * step,
        ),
    )
    opt = WeightOptions(method=method)
    fx = Effects(multiples=Multiples(copies=2), lines=Lines(count=30))
    panned = smear_animation(still, weights=opt, camera=_pan(T, step), effects=fx)
    world = smear_animation(moving, weights=opt, effects=fx)
    np.testing.assert_allclose(panned.delta_bar, world.delta_bar, atol=1e-12)
    assert np.abs(panned.delta_bar).max() > 0.1  # the still object does smear
    # outputs are mapped back: the panned result is the moving one, carried by the camera
    shift = np.arange(T)[:, None, None] * step
    np.testing.assert_allclose(panned.positions, world.positions + shift, atol=1e-9)
    np.testing.assert_allclose(
        panned.multiples.positions, world.multiples.positions + shift[:, None], atol=1e-9
    )
    assert panned.lines.points.shape == world.lines.points.shape


def test_a_fixed_camera_changes_nothing() -> None:
    anim = load_builtin("capsule_bend")
    M = _pan(anim.n_frames, np.zeros(3), rot=0.7)
    M[:, :3, 3] = [1.0, -2.0, 3.0]
    a = smear_animation(anim)
    b = smear_animation(anim, camera=M)
    np.testing.assert_allclose(b.delta_bar, a.delta_bar, atol=1e-10)
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9)


def test_to_camera_space_inverts_the_world_matrix() -> None:
    anim = load_builtin("capsule_bend")
    M = _pan(anim.n_frames, np.array([0.3, 0.1, 0.0]), rot=0.4)
    cam = to_camera_space(anim, M)
    np.testing.assert_allclose(transform_points(M, cam.X), anim.X, atol=1e-12)
    with pytest.raises(Exception, match="camera matrices"):
        to_camera_space(anim, M[:-1])
    bad = M.copy()
    bad[3, :3, :3] = 0.0
    with pytest.raises(Exception, match="invertible"):
        to_camera_space(anim, bad)


def test_bake_camera_space_uses_the_scene_camera(tmp_path) -> None:
    from click.testing import CliRunner

    from harness.cli import main

    (tmp_path / "follow.toml").write_text('[camera]\npath = "follow"\n')
    runs = {
        "world": [],
        "fixed": ["--camera-space"],
        "follow": ["--camera-space", "--scene", str(tmp_path / "follow.toml")],
    }
    beta = {}
    for name, extra in runs.items():
        out = tmp_path / name
        res = CliRunner().invoke(
            main, ["bake", "builtin:thrown", "--out", str(out), "--no-ply", *extra]
        )
        assert res.exit_code == 0, res.output
        with np.load(out / "smear.npz") as z:
            beta[name] = z["beta"]
            assert np.isfinite(z["positions"]).all()
    # a fixed camera is a rigid change of frame: the same weights
    np.testing.assert_allclose(beta["fixed"], beta["world"], atol=1e-9)
    # the follow camera tracks the subject: less motion seen, different weights
    assert not np.allclose(beta["follow"], beta["world"], atol=1e-3)


# ------------------------------------------------------------------ glTF camera animations

CAM_T0 = np.array([0.0, 0.5, 4.0])  # rest translation of node "cam"
CAM_STEP = 1.0  # distance it pans right over the clip (1 s)
CAM_YAW = 30.0  # degrees about +y: its right is (cos, 0, -sin) of that
CAM_YFOV = 0.7  # radians


def _grid_mesh(k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A bumpy ``k x k`` grid in the xy plane (not flat, so it has some depth)."""
    u, v = np.meshgrid(np.linspace(-1, 1, k), np.linspace(-1, 1, k), indexing="ij")
    V = np.stack([u.ravel(), v.ravel(), 0.3 * np.sin(2 * u.ravel()) * v.ravel()], axis=1)
    q = np.arange(k * k).reshape(k, k)
    a, b, c, d = q[:-1, :-1].ravel(), q[1:, :-1].ravel(), q[1:, 1:].ravel(), q[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def _panning_doc() -> dict:
    """A glTF document: a still mesh node ``box`` and, under a node ``rig``, a camera node
    ``cam`` (turned CAM_YAW about y, scaled 2x) whose translation pans right by CAM_STEP
    over one second; a second, orthographic camera node ``side``. The buffer is a
    base64 data URI."""
    import base64
    import math

    V, F = _grid_mesh()
    h = math.radians(CAM_YAW) / 2
    yaw = [0.0, math.sin(h), 0.0, math.cos(h)]
    right = np.array([math.cos(2 * h), 0.0, -math.sin(2 * h)])
    keys = np.array([0.0, 1.0])
    values = np.stack([CAM_T0, CAM_T0 + CAM_STEP * right])
    blob = bytearray()
    views, accessors = [], []

    def accessor(a: np.ndarray, dtype: str, ctype: int, atype: str, **extra: object) -> int:
        while len(blob) % 4:
            blob.append(0)
        data = np.ascontiguousarray(a, dtype=dtype).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        count = len(a)
        accessors.append(
            {"bufferView": len(views) - 1, "componentType": ctype, "count": count, "type": atype}
            | extra
        )
        return len(accessors) - 1

    pos = accessor(V, "<f4", 5126, "VEC3", min=V.min(0).tolist(), max=V.max(0).tolist())
    idx = accessor(F.ravel(), "<u2", 5123, "SCALAR")
    t_in = accessor(keys, "<f4", 5126, "SCALAR", min=[0.0], max=[1.0])
    t_out = accessor(values, "<f4", 5126, "VEC3")
    uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 3]}],
        "nodes": [
            {"name": "box", "mesh": 0},
            {"name": "rig", "children": [2]},
            {
                "name": "cam",
                "camera": 0,
                "translation": CAM_T0.tolist(),
                "rotation": yaw,
                "scale": [2.0, 2.0, 2.0],
            },
            {
                "name": "side",
                "camera": 1,
                "translation": [5.0, 0.0, 0.0],
                "rotation": [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)],
            },
        ],
        "cameras": [
            {
                "type": "perspective",
                "perspective": {"yfov": CAM_YFOV, "znear": 0.1, "zfar": 100.0, "aspectRatio": 1.5},
            },
            {
                "type": "orthographic",
                "orthographic": {"xmag": 2.0, "ymag": 2.0, "znear": 0.0, "zfar": 50.0},
            },
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}],
        "animations": [
            {
                "name": "pan",
                "samplers": [{"input": t_in, "output": t_out, "interpolation": "LINEAR"}],
                "channels": [{"sampler": 0, "target": {"node": 2, "path": "translation"}}],
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"uri": uri, "byteLength": len(blob)}],
    }


def _write(path, doc: dict):
    import json

    path.write_text(json.dumps(doc))  # NaN and Infinity are written as JSON extensions
    return path


def _panning_file(tmp_path):
    return _write(tmp_path / "pan.gltf", _panning_doc())


def _moved_left(still, M: np.ndarray):
    """``still`` moved by minus the camera's travel since frame 0 (a still camera)."""
    shift = M[:, None, :3, 3] - M[:1, None, :3, 3]
    return dataclasses.replace(still, X=still.X - shift, cameras={}), shift


def test_gltf_cameras_are_read_per_frame(tmp_path) -> None:
    import math

    from harness.io.gltf import load_gltf

    anim = load_gltf(_panning_file(tmp_path), fps=8)
    T = anim.n_frames
    assert T == 9 and list(anim.cameras) == ["cam", "side"]  # scene order
    cam = anim.cameras["cam"]
    assert cam.world.shape == (T, 4, 4) and cam.world.dtype == np.float64
    assert cam.projection == "perspective" and cam.yfov == pytest.approx(CAM_YFOV, rel=1e-7)
    assert cam.znear == pytest.approx(0.1) and cam.zfar == pytest.approx(100.0)
    assert cam.aspect_ratio == pytest.approx(1.5)
    a = math.radians(CAM_YAW)
    right = np.array([math.cos(a), 0.0, -math.sin(a)])
    u = np.arange(T) / (T - 1)
    # translation at each frame: the lerp of the keys (float32 in the file)
    np.testing.assert_allclose(cam.world[:, :3, 3], CAM_T0 + u[:, None] * right, atol=1e-6)
    R = cam.world[:, :3, :3]
    # the node's scale (2x) is removed: an orthonormal, right-handed rotation
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:, :, 0], np.broadcast_to(right, (T, 3)), atol=1e-6)  # right
    np.testing.assert_allclose(cam.world[:, 3], np.broadcast_to([0, 0, 0, 1.0], (T, 4)))
    side = anim.cameras["side"]
    assert side.projection == "orthographic" and (side.xmag, side.ymag) == (2.0, 2.0)
    np.testing.assert_allclose(side.world[:, :3, 3], np.broadcast_to([5.0, 0, 0], (T, 3)))
    with pytest.raises(TypeError):  # immutable like the other fields
        anim.cameras["x"] = cam  # type: ignore[index]
    assert not cam.world.flags.writeable


def test_cameras_follow_frame_selection_and_the_npz_cache(tmp_path) -> None:
    from harness.io.load import load_animation
    from harness.io.npzcache import load_npz, save_npz

    path = _panning_file(tmp_path)
    full = load_animation(path, fps=8)
    part = load_animation(path, fps=8, frames=(2, 6))
    np.testing.assert_array_equal(part.cameras["cam"].world, full.cameras["cam"].world[2:6])
    save_npz(full, tmp_path / "c.npz")
    back = load_npz(tmp_path / "c.npz")
    assert list(back.cameras) == list(full.cameras)
    lens = ("projection", "yfov", "znear", "zfar", "aspect_ratio", "xmag", "ymag")
    for name, cam in full.cameras.items():
        got = back.cameras[name]
        assert [getattr(got, k) for k in lens] == [getattr(cam, k) for k in lens]
        np.testing.assert_array_equal(got.world, cam.world)


def test_npz_cameras_are_validated(tmp_path) -> None:
    from harness.errors import InputError
    from harness.io.gltf import load_gltf
    from harness.io.npzcache import load_npz, save_npz

    save_npz(load_gltf(_panning_file(tmp_path), fps=8), tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as z:
        arrays = dict(z)
    cases = {
        "lacks camera_params": {"camera_params": None},
        "'camera_world' holds 1 NaN": {"camera_world": "nan"},
        "yfov": {"camera_params": "yfov"},
        "invertible": {"camera_world": "singular"},
        "'camera_world' has shape": {"camera_world": "short"},
    }
    for fragment, change in cases.items():
        bad = {k: v.copy() for k, v in arrays.items()}
        for key, how in change.items():
            if how is None:
                del bad[key]
            elif how == "nan":
                bad[key][0, 1, 0, 3] = np.nan
            elif how == "yfov":
                bad[key][0, 0] = 4.0
            elif how == "singular":
                bad[key][0, 3, :3, :3] = 0.0
            elif how == "short":
                bad[key] = bad[key][:, :-1]
        np.savez(tmp_path / "bad.npz", **bad)
        with pytest.raises(InputError, match=fragment) as err:
            load_npz(tmp_path / "bad.npz")
        assert err.value.path == str(tmp_path / "bad.npz")


def test_a_still_object_under_a_panning_gltf_camera_smears_like_one_moving_left(
    tmp_path,
) -> None:
    from harness.io.gltf import load_gltf
    from harness.render.camera_space import scene_camera
    from harness.render.scene import SceneSpec
    from smear import compute_weights

    still = load_gltf(_panning_file(tmp_path), fps=8)
    assert np.ptp(still.X, axis=0).max() == 0.0  # the mesh does not move in the world
    scene = SceneSpec().replace(camera={"path": "gltf"})
    M, path = scene_camera(still, scene)
    assert path == "gltf"
    np.testing.assert_array_equal(M, still.cameras["cam"].world)
    moved, shift = _moved_left(still, M)
    assert np.abs(shift[-1]).max() > 0.5  # the camera does pan
    seen = compute_weights(to_camera_space(still, M))
    world = compute_weights(moved)
    np.testing.assert_allclose(seen.delta_bar, world.delta_bar, atol=1e-10)
    assert np.abs(world.delta_bar).max() > 0.5  # the still object smears
    assert np.abs(compute_weights(still).delta_bar).max() < 1e-12  # but not in world space
    fx = Effects(multiples=Multiples(copies=2), lines=Lines(count=10))
    panned = smear_animation(still, camera=M, effects=fx)
    left = smear_animation(moved, effects=fx)
    np.testing.assert_allclose(panned.delta_bar, left.delta_bar, atol=1e-10)
    np.testing.assert_allclose(panned.positions, left.positions + shift, atol=1e-9)


def test_bake_camera_space_with_the_gltf_camera(tmp_path) -> None:
    import json

    from click.testing import CliRunner

    from harness.cli import main
    from harness.io.gltf import load_gltf
    from smear import compute_weights

    path = _panning_file(tmp_path)
    (tmp_path / "gltf.toml").write_text('[camera]\npath = "gltf"\nnode = "cam"\n')
    out = tmp_path / "bake"
    args = ["bake", str(path), "--fps", "8", "--out", str(out), "--no-ply", "--camera-space"]
    res = CliRunner().invoke(main, [*args, "--scene", str(tmp_path / "gltf.toml")])
    assert res.exit_code == 0, res.output
    still = load_gltf(path, fps=8)
    moved, _ = _moved_left(still, still.cameras["cam"].world)
    with np.load(out / "smear.npz") as z:
        np.testing.assert_allclose(z["weights"], compute_weights(moved).delta_bar, atol=1e-10)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["options"]["camera_space"] == {"path": "gltf", "node": "cam"}


def test_gltf_camera_path_gives_the_gltf_camera_poses(tmp_path) -> None:
    import math

    from harness.io.gltf import load_gltf
    from harness.render.camera_space import pose_matrix
    from harness.render.scene import CameraSpec, camera_path, parse_scene

    anim = load_gltf(_panning_file(tmp_path), fps=8)
    spec = parse_scene({"camera": {"path": "gltf"}}).camera
    M = anim.cameras["cam"].world
    poses = camera_path(anim.X, spec, anim=anim)
    assert len(poses) == anim.n_frames
    for k, pose in enumerate(poses):
        np.testing.assert_allclose(pose.origin, M[k, :3, 3], atol=1e-12)
        np.testing.assert_allclose(np.subtract(pose.origin, pose.target), M[k, :3, 2], atol=1e-12)
        np.testing.assert_allclose(pose.up, M[k, :3, 1], atol=1e-12)
        assert pose.fov == pytest.approx(math.degrees(CAM_YFOV), rel=1e-7)  # vertical, degrees
        np.testing.assert_allclose(pose_matrix(pose), M[k], atol=1e-12)  # the same camera
    # rows showing other input frames (a render of --frames 3:6) get those frames' camera
    some = camera_path(anim.X[3:6], spec, anim=anim, frame_index=[3, 4, 5])
    assert [p.origin for p in some] == [p.origin for p in poses[3:6]]
    # the other (orthographic) node cannot be rendered
    with pytest.raises(InputError, match="'side' is orthographic"):
        camera_path(anim.X, CameraSpec(path="gltf", node="side"), anim=anim)


def test_render_looks_through_the_gltf_camera(tmp_path, monkeypatch) -> None:
    """``smear render --camera gltf --frames 2:4`` (32x32, 1 spp) sets the glTF camera of
    frames 2 and 3 (the renderer's camera calls are recorded)."""
    from click.testing import CliRunner

    from harness.cli import main
    from harness.io.gltf import load_gltf
    from harness.render.mitsuba_backend import MitsubaRenderer

    path = _panning_file(tmp_path)
    seen = []
    set_camera = MitsubaRenderer.set_camera

    def record(self, pose):  # type: ignore[no-untyped-def]
        seen.append(pose)
        return set_camera(self, pose)

    monkeypatch.setattr(MitsubaRenderer, "set_camera", record)
    args = ["render", str(path), "--out", str(tmp_path / "r"), "--camera", "gltf"]
    args += ["--frames", "2:4", "--res", "32", "--spp", "1", "--no-denoise", "--no-video"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r" / "frames" / "frame_0003.png").is_file()
    M = load_gltf(path).cameras["cam"].world
    assert len(seen) == 2
    for pose, k in zip(seen, (2, 3), strict=True):
        np.testing.assert_allclose(pose.origin, M[k, :3, 3], atol=1e-12)


def test_gltf_camera_errors(tmp_path) -> None:
    from harness.io.gltf import load_gltf
    from harness.render.scene import CameraSpec, SceneSpec, camera_path, parse_scene

    anim = load_gltf(_panning_file(tmp_path), fps=8)
    # path = "gltf" on an input without a camera
    plain = load_builtin("thrown")
    with pytest.raises(InputError, match="needs a camera node in the input, and it has none"):
        camera_path(plain.X, CameraSpec(path="gltf"), anim=plain)
    with pytest.raises(InputError, match="this command has none"):
        camera_path(plain.X, CameraSpec(path="gltf"))  # no animation given
    from harness.render.camera_space import scene_camera

    with pytest.raises(InputError, match="has none"):
        scene_camera(plain, SceneSpec().replace(camera={"path": "gltf"}))
    # an unknown node name lists the camera nodes
    with pytest.raises(InputError, match=r"node = 'box' is not a camera node.*'cam', 'side'"):
        camera_path(anim.X, CameraSpec(path="gltf", node="box"), anim=anim)
    with pytest.raises(InputError, match=r"\[camera\] node"):
        parse_scene({"camera": {"path": "gltf", "node": 3}}, source="s.toml")
    with pytest.raises(InputError, match="path"):
        parse_scene({"camera": {"path": "gltfs"}}, source="s.toml")


def test_bake_gltf_camera_without_camera_is_an_error(tmp_path) -> None:
    from click.testing import CliRunner

    from harness.cli import main

    (tmp_path / "gltf.toml").write_text('[camera]\npath = "gltf"\n')
    args = ["bake", "builtin:thrown", "--out", str(tmp_path / "b"), "--no-ply"]
    args += ["--camera-space", "--scene", str(tmp_path / "gltf.toml")]
    res = CliRunner().invoke(main, args)
    assert res.exit_code != 0
    assert "needs a camera node in the input" in res.output


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        (lambda d: d["nodes"][2].update(camera=5), ['nodes[2] ("cam")', "cameras[5]"]),
        (lambda d: d["nodes"][2].update(camera="0"), ['nodes[2] ("cam")', "cameras['0']"]),
        (
            lambda d: d["cameras"][0]["perspective"].update(yfov=float("nan")),
            ['nodes[2] ("cam")', "non-finite 'yfov'"],
        ),
        (
            lambda d: d["cameras"][0]["perspective"].update(yfov=float("inf")),
            ['nodes[2] ("cam")', "non-finite 'yfov'"],
        ),
        (lambda d: d["cameras"][0]["perspective"].update(yfov=0.0), ["yfov 0", "(0, pi)"]),
        (lambda d: d["cameras"][0]["perspective"].update(yfov=3.2), ["yfov 3.2", "(0, pi)"]),
        (lambda d: d["cameras"][0]["perspective"].update(yfov="0.7"), ["non-numeric 'yfov'"]),
        (lambda d: d["cameras"][0]["perspective"].pop("yfov"), ["has no 'yfov'"]),
        (lambda d: d["cameras"][0]["perspective"].update(znear=0.0), ["znear 0", "> 0"]),
        (lambda d: d["cameras"][0]["perspective"].update(zfar=0.05), ["zfar 0.05 not greater"]),
        (lambda d: d["cameras"][0]["perspective"].update(aspectRatio=-1), ["aspectRatio -1"]),
        (lambda d: d["cameras"][0].update(type="fisheye"), ['type "fisheye"']),
        (lambda d: d["cameras"][1]["orthographic"].update(xmag=0.0), ["zero xmag"]),
        (lambda d: d["cameras"][1]["orthographic"].pop("zfar"), ['nodes[3] ("side")', "'zfar'"]),
        (lambda d: d["nodes"][2].update(scale=[-2.0, 2.0, 2.0]), ['"cam"', "mirrored"]),
        (lambda d: d["nodes"][1].update(scale=[0.0, 1.0, 1.0]), ['"cam"', "degenerate"]),
    ],
)
def test_gltf_camera_input_errors(tmp_path, edit, fragments) -> None:
    from harness.io.gltf import load_gltf

    doc = _panning_doc()
    edit(doc)
    path = _write(tmp_path / "bad.gltf", doc)
    with pytest.raises(InputError) as err:
        load_gltf(path, fps=8)
    assert err.value.path == str(path)
    for fragment in fragments:
        assert fragment in err.value.problem, err.value.problem


def test_info_lists_the_gltf_cameras(tmp_path) -> None:
    from click.testing import CliRunner

    from harness.cli import main

    res = CliRunner().invoke(main, ["info", str(_panning_file(tmp_path))])
    assert res.exit_code == 0, res.output
    assert "cameras   2" in res.output
    assert "  cam  yfov 40.1 deg" in res.output and "  side  orthographic" in res.output


def test_camera_dataclass_is_validated_and_follows_to_camera_space(tmp_path) -> None:
    from harness.io.gltf import load_gltf
    from smear import AnimationError, Camera

    anim = load_gltf(_panning_file(tmp_path), fps=8)
    M = anim.cameras["cam"].world
    # in its own frame the camera is the identity at every frame
    own = to_camera_space(anim, M).cameras["cam"].world
    np.testing.assert_allclose(own, np.broadcast_to(np.eye(4), own.shape), atol=1e-12)
    ok = {"world": M, "yfov": 0.5, "znear": 0.1}
    Camera(**ok)
    bad = [
        ({"world": M[:, :3]}, "shape"),
        ({"world": np.where(np.eye(4, dtype=bool), np.nan, M)}, "NaN"),
        ({"yfov": np.pi}, "yfov"),
        ({"znear": 0.0}, "znear"),
        ({"zfar": 0.05}, "zfar"),
        ({"projection": "fisheye"}, "projection"),
        ({"projection": "orthographic", "zfar": 5.0}, "xmag"),
    ]
    for change, fragment in bad:
        with pytest.raises(AnimationError, match=fragment):
            Camera(**{**ok, **change})
    with pytest.raises(AnimationError, match="camera 'c' has 3 frames, mesh has 9"):
        dataclasses.replace(anim, cameras={"c": Camera(**{**ok, "world": M[:3]})})
