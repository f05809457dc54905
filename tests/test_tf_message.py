"""``/tf`` messages: the conversion of a step's frame tree gives, transform by transform, exactly
what converting each relative pose alone gives; the writer's reused messages give the same bytes."""

from __future__ import annotations

import numpy as np

from vslog.log.messages import TfEncoder, frame_parent, tf_message
from vslog.model.se3 import invert, make_transform, matrix_to_quat, so3_exp


def _pose(rng: np.random.Generator) -> np.ndarray:
    return make_transform(so3_exp(rng.normal(size=3) * rng.uniform(0, 3)), rng.normal(size=3))


def test_tree_matches_each_transform_alone():
    rng = np.random.default_rng(11)
    for _ in range(20):
        world_T = {name: _pose(rng) for name in ("base", "flange", "e", "l", "r", "object")}
        nominal = {"l_nominal": _pose(rng), "r_nominal": _pose(rng)}
        msg = tf_message(world_T, 1_234_567_890, nominal)
        expected = []
        for name, T in world_T.items():
            parent = frame_parent(name, world_T)
            expected.append((parent, name, T if parent == "world" else invert(world_T[parent]) @ T))
        expected += [("e", name, T) for name, T in nominal.items()]
        assert len(msg.transforms) == len(expected) == 8
        for tr, (parent, name, rel) in zip(msg.transforms, expected, strict=True):
            assert (tr.parent_frame_id, tr.child_frame_id) == (parent, name)
            assert (tr.timestamp.seconds, tr.timestamp.nanos) == (1, 234_567_890)
            assert [tr.translation.x, tr.translation.y, tr.translation.z] == rel[:3, 3].tolist()
            assert [tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w] == matrix_to_quat(rel[:3, :3]).tolist()


def test_an_empty_tree_gives_an_empty_message():
    assert len(tf_message({}, 0).transforms) == 0


def test_the_encoder_gives_the_bytes_of_a_fresh_message_step_after_step():
    """One encoder over a run whose frame layout changes (frames come and go, ``e`` with its
    nominal cameras or not), at t = 0 (zero timestamps) and later, with poses whose numbers
    include zeros (the identity): each step's bytes are those of a freshly built message."""
    rng = np.random.default_rng(5)
    nominal = {"l_nominal": _pose(rng), "r_nominal": _pose(rng)}
    encoder = TfEncoder(nominal)
    layouts = [("base", "flange", "e", "l", "r", "object"), ("e", "l", "r", "object"), ("object",), (),
               ("e", "l", "r", "object"), ("flange", "l")]
    for k in range(60):
        names = layouts[k % len(layouts)]
        world_T = {name: (np.eye(4) if k % 7 == 0 else _pose(rng)) for name in names}
        t_ns = 0 if k < 3 else k * 33_333_333
        assert encoder.encode(world_T, t_ns) == tf_message(world_T, t_ns, nominal).SerializeToString(), (k, names)
    world_T = {"e": _pose(rng), "l": _pose(rng)}  # no nominal frames
    assert TfEncoder().encode(world_T, 5) == tf_message(world_T, 5).SerializeToString()
