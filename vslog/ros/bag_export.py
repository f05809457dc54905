"""``export_bag``: a vslog run log -> a rosbag2 (MCAP storage) that ROS 2 tools and Foxglove read,
with the ``topics.toml`` that imports it back (``vslog import OUT --topics OUT/topics.toml``).

Topics (:data:`EXPORT_TOPICS` for a stereo rig; a rig of 1, 3 or 4 cameras has the same per
camera, ``/vslog/<name>/...``, frame ``c0`` ...), every stamp the step's sim time in ns (as in the
run log):

- every camera's frames as ``sensor_msgs/msg/CompressedImage`` (``sensor_msgs/msg/Image`` rgb8
  for a log of raw frames), frame ``l`` / ``r`` (``c0`` ...), and with each frame its
  ``sensor_msgs/msg/CameraInfo``: the **nominal** calibration (what the controller used;
  ``cx = W/2 - 0.5`` in the ROS pixel convention, the right ``P`` with ``Tx = -fx b``);
- ``geometry_msgs/msg/TwistStamped``: the commanded and the measured twist of ``F_e`` in
  ``F_e`` (frame ``e``), one per step;
- ``sensor_msgs/msg/JointState`` per step (runs with a robot only);
- ``tf2_msgs/msg/TFMessage`` on ``/tf``: the run's frame tree (world, base, flange, e, the true
  and nominal cameras, object) at each step.

The topics file gives a stereo rig as ``[left]``/``[right]`` (its baseline in the right ``P``),
any other as ``[[camera]]`` tables with each camera's nominal pose in ``F_e``; a target of k > 1
markers as ``[[marker]]`` colours; a one-camera run's goal points (``p_star``).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vslog.errors import BadInput, OutputExists
from vslog.model import Rig, StereoRig, so3_log
from vslog.outputs import write_error
from vslog.vision import OBJECT_HSV, HsvRange

from . import messages as rm
from .topics import topics_toml

EXPORT_TOPICS = {
    "left_image": "/vslog/left/image/compressed",
    "left_camera_info": "/vslog/left/camera_info",
    "right_image": "/vslog/right/image/compressed",
    "right_camera_info": "/vslog/right/camera_info",
    "twist": "/vslog/twist_cmd",
    "twist_measured": "/vslog/twist_measured",
    "joint_states": "/vslog/joint_states",
    "tf": "/tf",
}
TOPICS_FILE = "topics.toml"
#: Frames and steps written between two calls of an export's ``progress`` callback.
PROGRESS_EVERY = 100


def camera_topics(rig: Rig, raw: bool) -> dict[str, str]:
    """Role -> topic of the rig's cameras: ``<name>_image`` (``/vslog/<name>/image/compressed``,
    or ``.../image_raw`` for raw frames) and ``<name>_camera_info`` (``/vslog/<name>/camera_info``);
    on a stereo rig those of :data:`EXPORT_TOPICS`."""
    image = "image_raw" if raw else "image/compressed"
    return {role: f"/vslog/{name}/{leaf}" for name in rig.names
            for role, leaf in ((f"{name}_image", image), (f"{name}_camera_info", "camera_info"))}


def _tf_message(frames: dict[str, np.ndarray], i: int, t_ns: int):
    """``tf2_msgs/msg/TFMessage`` of step ``i``: each frame relative to its parent in the run's tree."""
    from vslog.log.messages import frame_parent
    from vslog.model.se3 import invert, matrix_to_quat

    T = rm.typestore().types
    present = {n: a[i] for n, a in frames.items() if np.isfinite(a[i]).all()}
    out = []
    for name, w_T in present.items():
        p = frame_parent(name, present)
        rel = w_T if p == "world" else invert(present[p]) @ w_T
        q = matrix_to_quat(rel[:3, :3])  # x, y, z, w
        out.append(T["geometry_msgs/msg/TransformStamped"](
            header=rm.header(t_ns, p), child_frame_id=name,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=rel[0, 3], y=rel[1, 3], z=rel[2, 3]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))))
    return T["tf2_msgs/msg/TFMessage"](transforms=out)


def export_bag(run_path: str | os.PathLike, out: str | os.PathLike, *, force: bool = False,
               progress: Callable[[int, int], None] | None = None) -> dict:
    """Write the rosbag2 directory ``out`` (MCAP storage) and ``out/topics.toml``; return what was
    written (topic -> message count). Nothing is left at ``out`` when it fails.

    ``progress(done, total)`` is called as the frames of every camera and then the steps are
    written (``total`` = frames + steps; every :data:`PROGRESS_EVERY` of them and at the end)."""
    from vslog.log import read_run

    run = read_run(run_path)
    out = Path(out)
    if out.exists() and not force:
        raise OutputExists(out)
    rig = run.calibration_nominal
    if rig is None:
        raise BadInput(f"{run_path}: the run metadata has no nominal_rig: the camera infos cannot be written")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"{out}: cannot create its directory ({exc.strerror or exc})") from None
    if not os.access(out.parent, os.W_OK):
        raise BadInput(f"{out}: the directory {out.parent} is not writable")
    scratch = out.with_name(f".{out.name}.{os.getpid()}.partial")
    try:
        counts = _write_bag(run, rig, scratch, out, progress)
    except OSError as exc:  # a full disk, a file system that refuses: one line naming the bag
        raise write_error(out, exc) from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return counts


def _write_bag(run, rig: Rig, scratch: Path, out: Path, progress: Callable[[int, int], None] | None) -> dict:
    """The bag written as ``scratch/<name>`` (rosbag2 names its storage file after the directory),
    then moved to ``out``; topic -> message count."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    a = run.arrays
    t_step = np.array([int(round(float(t) * 1e9)) for t in a["sim_time"]], dtype=np.int64)
    frame_ids = rig.frame_ids
    raw = any(run.n_images(c) and run.encoded_image(c, 0).format not in ("jpeg", "jpg", "png") for c in frame_ids)
    topics = {k: v for k, v in EXPORT_TOPICS.items() if not k.endswith(("_image", "_camera_info"))}
    topics |= camera_topics(rig, raw)
    has_q = a["q"].ndim == 2 and a["q"].shape[1] > 0
    has_meas = bool(np.isfinite(a["v_meas"]).any())
    counts: dict[str, int] = {}
    ts = rm.typestore()
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir()
    tmp = scratch / out.name
    with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        img_type = "sensor_msgs/msg/Image" if raw else "sensor_msgs/msg/CompressedImage"
        types = {role: img_type if role.endswith("_image") else "sensor_msgs/msg/CameraInfo"
                 for role in camera_topics(rig, raw)}
        types |= {"twist": "geometry_msgs/msg/TwistStamped", "tf": "tf2_msgs/msg/TFMessage"}
        if has_meas:
            types["twist_measured"] = "geometry_msgs/msg/TwistStamped"
        if has_q:
            types["joint_states"] = "sensor_msgs/msg/JointState"
        conns = {role: w.add_connection(topics[role], mt, typestore=ts) for role, mt in types.items()}

        def put(role: str, t_ns: int, msg) -> None:
            w.write(conns[role], int(t_ns), rm.serialize(msg))
            counts[topics[role]] = counts.get(topics[role], 0) + 1

        total = sum(run.n_images(c) for c in frame_ids) + len(t_step)
        done = 0

        def advance() -> None:
            nonlocal done
            done += 1
            if progress is not None and (done % PROGRESS_EVERY == 0 or done == total):
                progress(done, total)

        if progress is not None:
            progress(0, total)
        # images and their camera infos, in time order per camera
        for i, (c, name, cam) in enumerate(zip(frame_ids, rig.names, rig.cameras, strict=True)):
            tx = -cam.fu * rig.baseline if isinstance(rig, StereoRig) and i == 1 else 0.0
            for k in range(run.n_images(c)):
                enc = run.encoded_image(c, k)
                t = int(round(enc.sim_time * 1e9))
                put(f"{name}_image", t, _image_msg(enc, t, c))
                put(f"{name}_camera_info", t, rm.camera_info(cam, t, c, tx))
                advance()
        frames = run.frames
        T = ts.types
        for i, t in enumerate(t_step):
            put("twist", t, rm.twist_stamped(a["v_cmd"][i], t, "e"))
            if has_meas and np.isfinite(a["v_meas"][i]).all():
                put("twist_measured", t, rm.twist_stamped(a["v_meas"][i], t, "e"))
            if has_q:
                q = a["q"][i]
                put("joint_states", t, T["sensor_msgs/msg/JointState"](
                    header=rm.header(t, "base"), name=[f"joint{j + 1}" for j in range(q.size)],
                    position=np.asarray(q, dtype=float), velocity=np.asarray(a["qdot"][i], dtype=float),
                    effort=np.zeros(0)))
            if frames:
                put("tf", t, _tf_message(frames, i, t))
            advance()
    (tmp / TOPICS_FILE).write_text(topics_toml({r: topics[r] for r in types if r != "tf"}, _experiment(run, rig),
                                               _colours(run), _camera_tables(rig, topics)), encoding="utf-8")
    if out.exists():
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    os.replace(tmp, out)
    return counts


def _image_msg(enc, t_ns: int, frame_id: str):
    T = rm.typestore().types
    data = np.frombuffer(enc.data, dtype=np.uint8)
    if enc.format in ("jpeg", "jpg", "png"):
        return T["sensor_msgs/msg/CompressedImage"](header=rm.header(t_ns, frame_id), format=enc.format, data=data)
    ch = rm.RAW_ENCODINGS.get(enc.format, 3)
    return T["sensor_msgs/msg/Image"](header=rm.header(t_ns, frame_id), height=int(enc.height), width=int(enc.width),
                                      encoding=enc.format, is_bigendian=0, step=int(enc.width) * ch, data=data)


def _camera_tables(rig: Rig, topics: dict[str, str]) -> list[dict[str, Any]] | None:
    """The ``[[camera]]`` tables of a rig that is not the stereo pair (None for it: ``[left]``,
    ``[right]``), each with its nominal pose in ``F_e``: the position and the rotation vector
    (deg) of ``e_T_c``."""
    if isinstance(rig, StereoRig):
        return None
    return [{"name": name, "image": topics[f"{name}_image"], "camera_info": topics[f"{name}_camera_info"],
             "position_m": [float(x) for x in cam.e_T_c[:3, 3]],
             "rotation_deg": [float(x) for x in np.rad2deg(so3_log(cam.e_T_c[:3, :3]))]}
            for name, cam in zip(rig.names, rig.cameras, strict=True)]


def _colours(run) -> HsvRange | tuple[HsvRange, ...]:
    """The target's colour (its one marker's, the object's orange without a target record), or its
    k > 1 markers' colours in order."""
    markers = (run.metadata.get("target") or {}).get("markers") or []
    boxes = tuple(HsvRange(*(int(x) for x in m["hsv"])) for m in markers)
    if len(boxes) > 1:
        return boxes
    return boxes[0] if boxes else OBJECT_HSV


def _experiment(run, rig: Rig) -> dict:
    """The ``[experiment]`` table: the law, s*, gains, and ``positioning_s`` midway between the
    last positioning step and the first secondary one (times from the first frame); a stereo
    pair's baseline; one camera's goal points ``p_star`` and depth (a run with the true depth
    gives the goal's: a recording has no true depth)."""
    a = run.arrays
    cfg = run.metadata.get("config", {}) or {}
    t = np.asarray(a["sim_time"], dtype=float)
    first = run.image_steps(rig.frame_ids[0])
    t0 = t[first[0]] if first.size and first[0] >= 0 else t[0]
    pos = np.asarray(a["phase"]) == 1
    if pos.all():
        positioning_s = float(t[-1] - t0) + 1.0
    elif not pos.any():
        positioning_s = 0.0
    else:
        k = int(np.argmin(pos))  # first secondary step
        positioning_s = float(0.5 * (t[k - 1] + t[k]) - t0) if k > 0 else 0.0
    exp: dict[str, Any] = {"law": run.law, "s_star": [float(x) for x in cfg.get("s_star", a["s_star"][0])]}
    if rig.n_cameras == 1:
        depth = cfg.get("depth", "desired")
        exp |= {"p_star": [float(x) for x in np.ravel(cfg["p_star"])] if cfg.get("p_star") is not None else None,
                "depth": "desired" if depth in ("true", "desired") else depth}
    if isinstance(rig, StereoRig):
        exp["baseline"] = rig.baseline
    return exp | {"positioning_s": positioning_s, "lambda": cfg.get("lambda"), "gamma": cfg.get("gamma"),
                  "interaction": cfg.get("interaction")}
