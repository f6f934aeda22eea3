"""`run --video`: record the first CPU episode of an evaluation as an mp4."""

from __future__ import annotations

from pathlib import Path

from coronarybench.errors import InputError


class Recorder:
    """Wraps the env: renders every step of the first episode and writes it as an mp4."""

    def __init__(self, env, path: str) -> None:
        self.env, self.path, self.frames, self.done = env, Path(path), [], False
        if not self.path.parent.is_dir():
            raise InputError(self.path, "folder of the video file does not exist")

    def _grab(self) -> None:
        if self.done:
            return
        try:
            self.frames.append(self.env.render())
        except Exception as err:  # noqa: BLE001  (any GL failure: say how to render headless)
            raise InputError(
                "--video",
                f"MuJoCo cannot render here ({type(err).__name__}); set MUJOCO_GL=egl (needs "
                "libegl1) or MUJOCO_GL=osmesa (needs libosmesa6)",
            ) from None

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._grab()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._grab()
        if (out[2] or out[3]) and not self.done:
            self.done = True
            self._write()
        return out

    def _write(self) -> None:
        import cv2

        h, w = self.frames[0].shape[:2]
        fps = float(self.env.metadata.get("render_fps", 7.5))
        vw = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not vw.isOpened():
            raise InputError(self.path, "cannot write the video file")
        for f in self.frames:
            vw.write(f[:, :, ::-1].copy())
        vw.release()
        self.frames = []
