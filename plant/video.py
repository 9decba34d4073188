"""Offscreen video of a run (`redbot-hil run --video FILE.gif`), from the plant's trajectory dump.

    render_gif(config, trajectory_npz, out_path, fps=25, size=(320, 240)) -> dict

The plant writes qpos per answered command (`plant --trajectory`); here the same MuJoCo model
variant is rebuilt, each frame's qpos set, mj_forward, and rendered with mujoco.Renderer on an
offscreen GL backend (MUJOCO_GL=egl or osmesa, chosen by redbot_hil.run.gl_backend). Frames are
written as an animated GIF with Pillow (matplotlib's dependency), since no video encoder is
installed. A tracking camera follows the torso.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def render_gif(config, trajectory_npz: str | Path, out_path: str | Path, fps: int = 25,
               size: tuple[int, int] = (320, 240), backend: str | None = None) -> dict:
    if backend:
        os.environ.setdefault("MUJOCO_GL", backend)
    else:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    from PIL import Image

    from plant.model import Variant, load_model

    data_npz = np.load(trajectory_npz)
    qpos, t = data_npz["qpos"], data_npz["time_s"]
    if len(qpos) == 0:
        return {"path": None, "frames": 0, "error": "the plant answered no command: nothing to render"}
    model = load_model(Variant(root=config.plant.root, physics_dt_s=config.plant.physics_dt_s))
    if model.nq != qpos.shape[1]:
        return {"path": None, "frames": 0, "error": f"trajectory has {qpos.shape[1]} qpos, model {model.nq}"}
    data = mujoco.MjData(model)
    w, h = size
    renderer = mujoco.Renderer(model, h, w)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = 1
    cam.distance, cam.elevation, cam.azimuth = 0.9, -10.0, 90.0
    frames, next_t = [], float(t[0])
    for q, ti in zip(qpos, t):
        if ti + 1e-9 < next_t:
            continue
        next_t += 1.0 / fps
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, cam)
        frames.append(Image.fromarray(renderer.render()))
    renderer.close()
    frames[0].save(out_path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return {"path": str(out_path), "frames": len(frames), "fps": fps, "size": [w, h],
            "gl": os.environ.get("MUJOCO_GL")}
