"""``advcurio-convert-robonet``: RoboNet HDF5 files -> a LeRobotDataset that trains with ``--policy.type=advcurio``.

Examples::

    advcurio-convert-robonet --src=robonet_sampler/hdf5 --repo_id=local/robonet_sampler --root=data/robonet_sampler
    advcurio-convert-robonet --src=hdf5/ --robot=sawyer --camera=0 --image_size=48,64 --repo_id=me/robonet_sawyer
    advcurio-convert-robonet --src=one_trajectory.hdf5 --repo_id=local/one --video=false

Exit status: 0 when at least one file was converted, 1 when none was (or ``--strict`` met a file it
had to skip) or the environment failed the run (disk full, read-only ``--root``; ``--root`` is left
as it was), 2 for bad input, 3 when the hub push failed (the local dataset is complete then).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot_advcurio.cli._cli import ENVIRONMENT, SIZE_HINT, fail, os_error, parse, size_flags
from lerobot_advcurio.data.lerobot_io import PushError

PROG = "advcurio-convert-robonet"


@dataclass
class ConvertRoboNetConfig:
    """Conversion settings (every field is a ``--flag``; ``--config_path=FILE.json`` loads them from a file).

    Args:
        src: a folder of RoboNet ``*.hdf5`` files (the release's ``hdf5/`` folder or the sampler), not
            searched recursively, or one ``.hdf5`` file. Required.
        repo_id: LeRobot dataset id, ``user/name``; default ``local/robonet`` (``local/robonet_<robot>``
            with ``--robot``).
        root: dataset folder; default ``outputs/datasets/<name>`` (the repo id after its slash). Must be new or empty, or hold a
            dataset and ``--overwrite=true``.
        robot: keep only files whose ``metadata`` robot is this one (case-insensitive; ``a,b`` for
            several). Default: every robot (``robot_type`` is ``mixed`` when there are several).
        camera: camera index ``i`` (``env/cam{i}_video``) that becomes ``observation.images.top``.
        image_size: ``H,W`` of the stored images (RoboNet's loader: 48,64), 8 to 1024 pixels per side;
            area interpolation when shrinking.
        target_adim: action size of the dataset. RoboNet's 4-D autograsp actions get the imputed
            gripper as 5th value; files whose actions fit neither way are skipped.
        target_sdim: state size of the dataset (RoboNet: 5); files with another size are skipped.
        fps: frame rate written into the dataset (RoboNet files have none; the advcurio policy
            counts frames, so this only sets timestamps).
        video: store the camera as MP4 video (``false``: PNG images, lossless).
        overwrite: replace the dataset already at ``root``.
        strict: fail (exit 1, nothing written) when any file has to be skipped.
        push_to_hub: upload with ``LeRobotDataset.push_to_hub`` after the local dataset is complete.
        progress: show a tqdm progress bar.
    """

    src: str | None = None
    repo_id: str | None = None
    root: str | None = None
    robot: str | None = None
    camera: int = 0
    image_size: tuple[int, int] = (48, 64)
    target_adim: int = 5
    target_sdim: int = 5
    fps: int = 10
    video: bool = True
    overwrite: bool = False
    strict: bool = False
    push_to_hub: bool = False
    progress: bool = True

    def robots(self) -> tuple[str, ...]:
        return tuple(r.strip() for r in (self.robot or "").split(",") if r.strip())

    def resolved(self) -> tuple[str, Path]:
        suffix = "_" + "_".join(self.robots()).lower() if self.robots() else ""
        repo_id = self.repo_id or f"local/robonet{suffix}"
        from lerobot_advcurio.data.lerobot_io import default_root

        root = Path(self.root) if self.root else default_root(repo_id)
        return repo_id, root


def run(cfg: ConvertRoboNetConfig) -> dict:
    from lerobot_advcurio.data.robonet import ConversionError, ConvertSpec, convert

    if not cfg.src:
        raise ConversionError("--src is required: a folder of RoboNet *.hdf5 files or one .hdf5 file")
    repo_id, root = cfg.resolved()
    spec = ConvertSpec(
        image_size=tuple(cfg.image_size),
        camera=cfg.camera,
        target_adim=cfg.target_adim,
        target_sdim=cfg.target_sdim,
        robots=cfg.robots(),
        video=cfg.video,
        fps=cfg.fps,
    )
    summary = convert(
        cfg.src,
        root,
        repo_id,
        spec,
        strict=cfg.strict,
        overwrite=cfg.overwrite,
        progress=cfg.progress,
        report=lambda line: _stderr(f"{PROG}: {line}"),
    )
    if cfg.push_to_hub:
        push(repo_id, root)
        summary["pushed"] = True
    return summary


def push(repo_id: str, root: Path) -> None:
    from lerobot_advcurio.data.lerobot_io import push_dataset

    push_dataset(
        repo_id, root, retry_hint=f"push it later with LeRobotDataset({repo_id!r}, root={str(root)!r}).push_to_hub()"
    )


def _stderr(line: str) -> None:
    from tqdm.auto import tqdm

    tqdm.write(line, file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    args = size_flags(sys.argv[1:] if argv is None else argv)
    cfg = parse(ConvertRoboNetConfig, PROG, args, hints={"image_size": SIZE_HINT})

    from lerobot_advcurio.data.robonet import ConversionError, NothingConvertedError

    try:
        summary = run(cfg)
    except ConversionError as e:
        fail(PROG, str(e))
    except NothingConvertedError as e:
        fail(PROG, str(e), 1)
    except PushError as e:
        fail(PROG, str(e), 3)
    except OSError as e:  # disk full, read-only --root, ...: the partial build is removed
        fail(
            PROG,
            os_error(
                e,
                cfg.resolved()[1].resolve(),
                rerun="rerun (--root is left as it was)",
                not_writable="choose a writable --root",
            ),
            ENVIRONMENT,
        )
    print(
        f"converted {summary['converted']} of {summary['files']} RoboNet file(s) ({len(summary['skipped'])} skipped, "
        f"{summary['filtered']} filtered) -> {summary['root']} ({summary['repo_id']}): {summary['frames']} frames, "
        f"robot_type {summary['robot_type']}, gripper imputed in {summary['imputed_gripper']} file(s)"
    )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
