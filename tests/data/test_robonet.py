"""advcurio-convert-robonet: RoboNet HDF5 (mp4 and jpg, RGB and BGR, 4-D autograsp and 5-D actions) -> LeRobotDataset.

The tests write their own files in RoboNet's layout: ``env/state``, ``policy/actions``, ``env`` attrs
``n_cams``/``cam_encoding``, ``env/cam{i}_video/frames`` (mp4 bytes) or ``frame{t}`` (jpg bytes) with
``shape``/``T``/``image_format``, ``metadata`` attrs ``robot``/``primitives``/``low_bound``/``high_bound``.
"""

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import av
import cv2
import h5py
import numpy as np
import pytest
from fixture_paths import ROOT
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_advcurio.cli.convert_robonet import main
from lerobot_advcurio.data.robonet import (
    ConversionError,
    ConvertSpec,
    NothingConvertedError,
    convert,
    impute_autograsp,
)

SRC_HW = (96, 128)  # downscaled 2x to RoboNet's 48 x 64
LOW = np.array([-0.5, -0.5, 0.0, -np.pi, 0.0], dtype=np.float32)
HIGH = np.array([0.5, 0.5, 0.3, np.pi, 1.0], dtype=np.float32)  # gripper midpoint 0.5 (exact in float32)
# quadrant colours (true RGB): red, green, blue; the 4th quadrant encodes the frame index
QUADS = [(200, 40, 40), (40, 200, 40), (40, 40, 200)]


def frame_rgb(t: int, palette=QUADS, hw=SRC_HW) -> np.ndarray:
    h, w = hw
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[: h // 2, : w // 2] = palette[0]
    img[: h // 2, w // 2 :] = palette[1]
    img[h // 2 :, : w // 2] = palette[2]
    img[h // 2 :, w // 2 :] = 30 + 20 * t
    return img


def expected_quadrants(t: int, palette=QUADS) -> np.ndarray:
    return np.array([*palette, (30 + 20 * t,) * 3], dtype=np.float64)


def quadrant_means(img: np.ndarray) -> np.ndarray:
    """Mean colour of each quadrant's interior (HWC), away from the block edges."""
    h, w = img.shape[:2]
    m = 4
    boxes = [(0, h // 2, 0, w // 2), (0, h // 2, w // 2, w), (h // 2, h, 0, w // 2), (h // 2, h, w // 2, w)]
    return np.array([img[a + m : b - m, c + m : d - m].reshape(-1, 3).mean(0) for a, b, c, d in boxes])


def mp4_bytes(frames: np.ndarray) -> np.ndarray:
    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=10)
        stream.height, stream.width = frames.shape[1:3]
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "8"}
        for img in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return np.frombuffer(buf.getvalue(), dtype=np.uint8)


def write_robonet(
    path: Path,
    *,
    T: int,
    encoding: str,
    image_format: str,
    adim: int,
    robot="sawyer",
    primitives="autograsp",
    seed=0,
    cams=(QUADS,),
    gripper=None,
) -> dict:
    """One RoboNet-layout trajectory: T images and states, T-1 actions. Returns the source arrays."""
    rng = np.random.default_rng(seed)
    state = rng.uniform(LOW, HIGH, size=(T, 5)).astype(np.float32)
    if gripper is not None:
        state[:, 4] = gripper[:T]
    actions = rng.normal(0, 0.05, size=(T - 1, adim)).astype(np.float32)
    with h5py.File(path, "w") as f:
        f.create_dataset("file_version", data="0.1.0")
        env = f.create_group("env")
        env.create_dataset("state", data=state)
        env.attrs["n_cams"] = len(cams)
        env.attrs["cam_encoding"] = encoding
        for i, palette in enumerate(cams):
            rgb = np.stack([frame_rgb(t, palette) for t in range(T)])
            # RoboNet's loader (hdf5_loader.load_camera_imgs) decodes either encoding to an RGB array
            # (imageio for mp4, cv2.imdecode(...)[:, :, ::-1] for jpg) and then reverses the channels
            # once more when image_format is 'BGR'. So a file that should load as `rgb` holds frames
            # whose standard RGB decode is `rgb` ('RGB') or `rgb` reversed ('BGR'), for mp4 and jpg alike.
            stored = rgb if image_format == "RGB" else rgb[..., ::-1]
            cam = env.create_group(f"cam{i}_video")
            if encoding == "mp4":
                data = cam.create_dataset("frames", data=mp4_bytes(stored))
                data.attrs["T"] = T
                data.attrs["shape"] = rgb.shape[1:]
                data.attrs["image_format"] = image_format
            else:
                for t in range(T):
                    # cv2 encodes BGR arrays: the reversal makes the file's standard RGB decode `stored`
                    jpg = cv2.imencode(".jpg", stored[t][..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 98])[1]
                    data = cam.create_dataset(f"frame{t}", data=jpg)
                    data.attrs["shape"] = rgb.shape[1:]
                    data.attrs["image_format"] = image_format
        f.create_group("policy").create_dataset("actions", data=actions)
        misc = f.create_group("misc")
        misc.create_dataset("camera_configuration", data="random")
        meta = f.create_group("metadata")
        meta.attrs["robot"] = robot
        meta.attrs["primitives"] = primitives
        meta.attrs["low_bound"] = LOW
        meta.attrs["high_bound"] = HIGH
    return {"state": state, "actions": actions, "T": T, "adim": adim}


GRIPPER = np.array([0.0, 1.0, 0.5, 0.7, 0.2, 1.0, 0.0, 0.5000001, 0.9], dtype=np.float32)  # 0.5: exactly mid


@pytest.fixture(scope="module")
def robonet(tmp_path_factory):
    """A folder of RoboNet files: 3 sawyer files that convert, 1 baxter file, 4 broken ones."""
    src = tmp_path_factory.mktemp("robonet")
    files = {
        "sawyer_mp4_rgb_4d.hdf5": write_robonet(
            src / "sawyer_mp4_rgb_4d.hdf5", T=9, encoding="mp4", image_format="RGB", adim=4, gripper=GRIPPER, seed=1
        ),
        "sawyer_jpg_bgr_5d.hdf5": write_robonet(
            src / "sawyer_jpg_bgr_5d.hdf5",
            T=6,
            encoding="jpg",
            image_format="BGR",
            adim=5,
            seed=2,
            cams=(QUADS, QUADS[::-1]),
        ),
        "sawyer_mp4_bgr_5d.hdf5": write_robonet(
            src / "sawyer_mp4_bgr_5d.hdf5", T=7, encoding="mp4", image_format="BGR", adim=5, seed=3
        ),
        "baxter_jpg_rgb_4d.hdf5": write_robonet(
            src / "baxter_jpg_rgb_4d.hdf5",
            T=5,
            encoding="jpg",
            image_format="RGB",
            adim=4,
            robot="baxter",
            gripper=GRIPPER[::-1],
            seed=4,
        ),
    }
    good = (src / "sawyer_mp4_rgb_4d.hdf5").read_bytes()
    (src / "truncated.hdf5").write_bytes(good[: len(good) // 2])
    write_robonet(src / "no_actions.hdf5", T=5, encoding="jpg", image_format="BGR", adim=5)
    with h5py.File(src / "no_actions.hdf5", "a") as f:
        del f["policy"]
    write_robonet(src / "not_autograsp_4d.hdf5", T=5, encoding="jpg", image_format="BGR", adim=4, primitives="none")
    write_robonet(src / "bad_video.hdf5", T=5, encoding="mp4", image_format="RGB", adim=5)
    with h5py.File(src / "bad_video.hdf5", "a") as f:
        data = f["env/cam0_video/frames"][()]
        del f["env/cam0_video/frames"]
        f["env/cam0_video"].create_dataset("frames", data=data[: len(data) // 3])
    return src, files


@pytest.fixture(scope="module")
def converted(robonet, tmp_path_factory):
    """The CLI's main run on the folder in this process (a child would spend 4 s importing what this
    process has), its output captured: sawyer only, PNG frames (lossless), so pixel checks see only
    decode + resize."""
    src, _ = robonet
    root = tmp_path_factory.mktemp("out") / "sawyer"
    args = [f"--src={src}", "--repo_id=local/robonet", f"--root={root}", "--robot=sawyer", "--image_size=48,64"]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        main([*args, "--video=false", "--progress=false"])  # returns: exit status 0
    return root, SimpleNamespace(stdout=stdout.getvalue(), stderr=stderr.getvalue())


def load(root, repo_id="local/robonet"):
    return LeRobotDataset(repo_id, root=root, video_backend="pyav")


def episodes(ds):
    """Per source file: (episode frames HWC uint8-like floats 0..255, states, actions)."""
    table = ds.hf_dataset.with_format("numpy")
    ep = np.asarray(table["episode_index"])
    out = {}
    for e in np.unique(ep):
        idx = np.flatnonzero(ep == e)
        items = [ds[int(i)] for i in idx]
        name = items[0]["task"].split(": ", 1)[1]
        images = np.stack([it["observation.images.top"].permute(1, 2, 0).numpy() * 255 for it in items])
        out[name] = (images, np.asarray(table["observation.state"])[idx], np.asarray(table["action"])[idx])
    return out


@pytest.mark.slow
def test_cli_converts_reports_skipped_files_and_filters_by_robot(converted):
    root, out = converted
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert (summary["files"], summary["converted"], summary["filtered"]) == (8, 3, 1)
    assert summary["filtered_robots"] == {"baxter": 1} and summary["robot_type"] == "sawyer"
    reasons = {s["file"]: s["reason"] for s in summary["skipped"]}
    assert set(reasons) == {"truncated.hdf5", "no_actions.hdf5", "not_autograsp_4d.hdf5", "bad_video.hdf5"}
    assert "not a readable HDF5 file" in reasons["truncated.hdf5"]
    assert "missing group policy" in reasons["no_actions.hdf5"]
    assert "only autograsp trajectories" in reasons["not_autograsp_4d.hdf5"]
    assert "mp4 video cannot be decoded" in reasons["bad_video.hdf5"]
    for name, reason in reasons.items():  # each skipped file named on stderr, one line each
        assert f"advcurio-convert-robonet: skipped {name}: {reason}" in out.stderr.splitlines()
    assert "converted 3 of 8 RoboNet file(s) (4 skipped, 1 filtered)" in out.stdout
    assert not root.with_name("sawyer.building").exists()


def test_stock_lerobot_loads_the_result_offline_with_sim_keys(converted, robonet):
    root, _ = converted
    ds = load(root)
    _, files = robonet
    sawyer = {k: v for k, v in files.items() if k.startswith("sawyer")}
    assert ds.num_episodes == 3 and ds.num_frames == sum(f["T"] - 1 for f in sawyer.values())  # last obs dropped
    assert ds.meta.robot_type == "sawyer"
    feats = ds.meta.features
    assert feats["observation.images.top"]["dtype"] == "image"
    assert tuple(feats["observation.images.top"]["shape"]) == (48, 64, 3)
    assert tuple(feats["observation.state"]["shape"]) == (5,) and tuple(feats["action"]["shape"]) == (5,)
    assert feats["action"]["names"] == ["dx.vel", "dy.vel", "dz.vel", "dyaw.vel", "grip.vel"]
    assert ds[0]["observation.images.top"].shape == (3, 48, 64)
    assert sorted(ds.meta.tasks.index) == sorted(f"robonet sawyer: {name}" for name in sawyer)
    sources = json.loads((root / "meta" / "robonet_sources.json").read_text())
    by_file = {s["file"]: s for s in sources}
    assert by_file["sawyer_mp4_rgb_4d.hdf5"]["imputed_gripper"] is True
    assert by_file["sawyer_jpg_bgr_5d.hdf5"]["encoding"] == "jpg"
    assert by_file["sawyer_mp4_bgr_5d.hdf5"]["image_format"] == "BGR"
    assert by_file["sawyer_mp4_bgr_5d.hdf5"]["source_image_shape"] == [*SRC_HW, 3]


def test_colours_and_channel_order_survive_decoding_and_resizing(converted):
    eps = episodes(load(converted[0]))
    for name, (images, _, _) in eps.items():
        tol = 4.0 if "mp4" in name else 2.0  # h264 / jpeg loss on flat blocks (seen: 2.0 / 0.0)
        for t, img in enumerate(images):
            got, want = quadrant_means(img), expected_quadrants(t)
            assert np.abs(got - want).max() < tol, (name, t, got.round(1), want)
        red = quadrant_means(images[0])[0]
        assert red[0] > 150 and red[2] < 80, (name, red)  # channel 0 is red: no RGB/BGR swap anywhere


def test_states_and_actions_equal_the_source_and_gripper_follows_the_rule(converted, robonet):
    _, files = robonet
    eps = episodes(load(converted[0]))
    for name, (_, states, actions) in eps.items():
        src = files[name]
        n = src["T"] - 1
        np.testing.assert_array_equal(states, src["state"][:n])
        np.testing.assert_array_equal(actions[:, : src["adim"]], src["actions"][:n])
    _, _, actions = eps["sawyer_mp4_rgb_4d.hdf5"]
    # gripper after action t = GRIPPER[t + 1]: high (1) when strictly above the midpoint 0.5, else low (0)
    np.testing.assert_array_equal(actions[:, 4], [1, 0, 1, 0, 1, 0, 1, 1])  # 0.5 itself -> low


def test_impute_autograsp_uses_the_next_state_and_the_bounds():
    actions = np.zeros((3, 4), dtype=np.float32)
    states = np.zeros((4, 5), dtype=np.float32)
    states[:, 4] = [9.0, 1.0, -1.0, 0.0]  # the first state is never used
    out = impute_autograsp(actions, states, low_bound=[-1, -1, -1, -1, -2.0], high_bound=[1, 1, 1, 1, 2.0])
    assert out.shape == (3, 5) and out[:, 4].tolist() == [2.0, -2.0, -2.0]


def test_video_all_robots_other_camera_single_file_and_overwrite(robonet, tmp_path):
    src, _ = robonet
    good = tmp_path / "good"
    good.mkdir()
    for name in ("sawyer_jpg_bgr_5d.hdf5", "baxter_jpg_rgb_4d.hdf5"):
        (good / name).write_bytes((src / name).read_bytes())
    root = tmp_path / "mixed"
    root.mkdir()  # an empty folder is fine
    summary = convert(good, root, "local/mixed", ConvertSpec(video=True), progress=False)
    assert summary["robot_type"] == "mixed" and summary["robots"] == ["baxter", "sawyer"]
    ds = load(root, "local/mixed")
    assert ds.meta.robot_type == "mixed" and ds.meta.features["observation.images.top"]["dtype"] == "video"
    for name, (images, _, _) in episodes(ds).items():
        assert np.abs(quadrant_means(images[0]) - expected_quadrants(0)).max() < 8, name  # + AV1 loss (seen: 2.2)

    # camera 1 of one file (its palette is reversed), replacing the dataset with --overwrite
    one = good / "sawyer_jpg_bgr_5d.hdf5"
    with pytest.raises(ConversionError, match="--overwrite=true"):
        convert(one, root, "local/mixed", ConvertSpec(camera=1), progress=False)
    summary = convert(one, root, "local/mixed", ConvertSpec(camera=1, video=False), overwrite=True, progress=False)
    assert summary["converted"] == 1 and summary["robot_type"] == "sawyer"
    images, _, _ = episodes(load(root, "local/mixed"))["sawyer_jpg_bgr_5d.hdf5"]
    assert np.abs(quadrant_means(images[2]) - expected_quadrants(2, QUADS[::-1])).max() < 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good", "mixed"]

    lines = []
    with pytest.raises(NothingConvertedError, match="nothing was converted"):
        convert(one, tmp_path / "cam5", "local/x", ConvertSpec(camera=5), progress=False, report=lines.append)
    assert lines == ["skipped sawyer_jpg_bgr_5d.hdf5: --camera=5 but the file has 2 camera(s) (cam0..cam1)"]
    assert not (tmp_path / "cam5").exists()


def run_main(capsys, *args):
    with pytest.raises(SystemExit) as exc:
        main(["--progress=false", *args])
    err = capsys.readouterr().err
    return exc.value.code, err


def test_strict_and_nothing_converted_exit_1_and_write_nothing(robonet, tmp_path, capsys):
    src, _ = robonet
    code, err = run_main(
        capsys, f"--src={src}", "--repo_id=local/s", f"--root={tmp_path / 's'}", "--strict=true", "--video=false"
    )
    assert code == 1 and "--strict and 4 file(s) could not be converted" in err and "nothing was written" in err
    code, err = run_main(capsys, f"--src={src / 'truncated.hdf5'}", "--repo_id=local/s", f"--root={tmp_path / 's'}")
    assert code == 1 and "skipped truncated.hdf5: not a readable HDF5 file" in err
    assert "nothing was converted" in err.splitlines()[-1]
    code, err = run_main(capsys, f"--src={src}", "--robot=widowx", "--repo_id=local/s", f"--root={tmp_path / 's'}")
    assert code == 1 and "no file is from robot widowx (found: baxter x1, sawyer x6)" in err  # filter comes first
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "flags,message",
    [
        ([], "--src is required"),
        (["--src=/nonexistent/robonet"], "does not exist"),
        (["--src=SRC", "--image_size=48"], "write it as H,W, e.g. --image_size=48,64"),
        (["--src=SRC", "--image_size=4,4"], "image_size must be at least 8x8"),
        (["--src=SRC", "--repo_id=noslash"], "repo_id must look like 'user/name'"),
        (["--src=SRC", "--camera=-1"], "--camera must be >= 0"),
        (["--src=EMPTY"], "no *.hdf5 files"),
    ],
)
def test_bad_input_one_line_error_exit_2_nothing_written(robonet, tmp_path, capsys, flags, message):
    src, _ = robonet
    (tmp_path / "empty").mkdir()
    flags = [f.replace("SRC", str(src)).replace("EMPTY", str(tmp_path / "empty")) for f in flags]
    code, err = run_main(capsys, f"--root={tmp_path / 'ds'}", *flags)
    assert code == 2 and message in err, err
    assert err.strip().count("\n") == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


def test_root_that_is_not_a_dataset_is_refused(robonet, tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    code, err = run_main(capsys, f"--src={robonet[0]}", f"--root={folder}", "--overwrite=true")
    assert code == 2 and "is not a LeRobot dataset" in err
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_push_to_hub_offline_fails_clearly_after_local_dataset_is_complete(robonet, tmp_path, capsys):
    root = tmp_path / "ds"
    code, err = run_main(
        capsys,
        f"--src={robonet[0] / 'sawyer_jpg_bgr_5d.hdf5'}",
        "--repo_id=someone/robonet_test",
        f"--root={root}",
        "--video=false",
        "--push_to_hub=true",
    )
    assert code == 3 and "push to the hub failed" in err and "nothing was uploaded" in err
    assert err.strip().count("\n") == 0, err
    assert load(root, "someone/robonet_test").num_episodes == 1


@pytest.mark.slow
def test_converted_dataset_trains_with_lerobot_train(converted, tmp_path):
    out_dir = tmp_path / "train"
    cmd = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        "--policy.type=advcurio",
        "--policy.preset=tiny",
        "--policy.device=cpu",
        "--trackio.enable=false",
        "--num_workers=0",
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/robonet",
        f"--dataset.root={converted[0]}",
        "--steps=2",
        "--batch_size=2",
        f"--output_dir={out_dir}",
        "--save_freq=2",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    assert (out_dir / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def test_target_adim_4_keeps_the_4d_actions_as_stored(robonet, tmp_path, capsys):
    src, files = robonet
    folder = tmp_path / "src"
    folder.mkdir()
    for name in ("sawyer_mp4_rgb_4d.hdf5", "baxter_jpg_rgb_4d.hdf5", "sawyer_jpg_bgr_5d.hdf5"):
        (folder / name).write_bytes((src / name).read_bytes())
    root = tmp_path / "ds4"
    main(
        [
            "--progress=false",
            f"--src={folder}",
            "--repo_id=local/robonet4",
            f"--root={root}",
            "--target_adim=4",
            "--video=false",
        ]
    )  # returns (exit 0): at least one file converted
    out = capsys.readouterr()
    summary = json.loads(out.out.strip().splitlines()[-1])
    assert (summary["files"], summary["converted"], summary["imputed_gripper"]) == (3, 2, 0)
    assert summary["skipped"] == [{"file": "sawyer_jpg_bgr_5d.hdf5", "reason": "actions are 5-D but --target_adim=4"}]
    ds = load(root, "local/robonet4")
    feats = ds.meta.features
    assert tuple(feats["action"]["shape"]) == (4,) and feats["action"]["names"] == [f"action_{i}" for i in range(4)]
    assert tuple(feats["observation.state"]["shape"]) == (5,)
    eps = episodes(ds)
    assert sorted(eps) == ["baxter_jpg_rgb_4d.hdf5", "sawyer_mp4_rgb_4d.hdf5"]
    for name, (_, states, actions) in eps.items():
        source = files[name]
        assert source["adim"] == 4 and actions.shape == (source["T"] - 1, 4)
        np.testing.assert_array_equal(actions, source["actions"])  # all T-1 actions, nothing appended or cut
        np.testing.assert_array_equal(states, source["state"][: source["T"] - 1])
    sources = json.loads((root / "meta" / "robonet_sources.json").read_text())
    assert {s["file"]: (s["imputed_gripper"], s["source_action_dim"]) for s in sources} == {
        "baxter_jpg_rgb_4d.hdf5": (False, 4),
        "sawyer_mp4_rgb_4d.hdf5": (False, 4),
    }


def test_file_with_another_state_size_is_skipped_naming_the_dimension(robonet, tmp_path, capsys):
    src, files = robonet
    folder = tmp_path / "src"
    folder.mkdir()
    for name in ("sawyer_jpg_bgr_5d.hdf5", "baxter_jpg_rgb_4d.hdf5"):
        (folder / name).write_bytes((src / name).read_bytes())
    write_robonet(folder / "state_7d.hdf5", T=5, encoding="jpg", image_format="BGR", adim=5, seed=5)
    state7 = np.random.default_rng(5).uniform(-1, 1, size=(5, 7)).astype(np.float32)
    with h5py.File(folder / "state_7d.hdf5", "a") as f:
        del f["env/state"]
        f["env"].create_dataset("state", data=state7)
    root = tmp_path / "ds"
    main(["--progress=false", f"--src={folder}", "--repo_id=local/sdim", f"--root={root}", "--video=false"])
    out = capsys.readouterr()  # no SystemExit: exit status 0, the other files were converted
    reason = "state is 7-D but --target_sdim=5 (a dataset has one state size)"
    assert f"advcurio-convert-robonet: skipped state_7d.hdf5: {reason}" in out.err.splitlines()
    summary = json.loads(out.out.strip().splitlines()[-1])
    assert summary["skipped"] == [{"file": "state_7d.hdf5", "reason": reason}]
    assert (summary["files"], summary["converted"]) == (3, 2)
    assert "converted 2 of 3 RoboNet file(s) (1 skipped, 0 filtered)" in out.out
    ds = load(root, "local/sdim")
    assert tuple(ds.meta.features["observation.state"]["shape"]) == (5,)
    assert sorted(ds.meta.tasks.index) == [
        "robonet baxter: baxter_jpg_rgb_4d.hdf5",
        "robonet sawyer: sawyer_jpg_bgr_5d.hdf5",
    ]
    assert ds.num_frames == (files["sawyer_jpg_bgr_5d.hdf5"]["T"] - 1) + (files["baxter_jpg_rgb_4d.hdf5"]["T"] - 1)

    # the same folder with --target_sdim=7: now the 7-D file is the one kept, its state stored as is
    root7 = tmp_path / "ds7"
    main(
        [
            "--progress=false",
            f"--src={folder}",
            "--repo_id=local/sdim7",
            f"--root={root7}",
            "--target_sdim=7",
            "--video=false",
        ]
    )
    out = capsys.readouterr()
    for name in ("sawyer_jpg_bgr_5d.hdf5", "baxter_jpg_rgb_4d.hdf5"):
        reason = "state is 5-D but --target_sdim=7 (a dataset has one state size)"
        assert f"advcurio-convert-robonet: skipped {name}: {reason}" in out.err.splitlines()
    eps = episodes(load(root7, "local/sdim7"))
    assert list(eps) == ["state_7d.hdf5"]
    np.testing.assert_array_equal(eps["state_7d.hdf5"][1], state7[:4])


def test_a_file_without_states_is_skipped_and_video_needs_a_wide_enough_frame(robonet, tmp_path, capsys):
    src, _ = robonet
    folder = tmp_path / "src"
    folder.mkdir()
    (folder / "sawyer_jpg_bgr_5d.hdf5").write_bytes((src / "sawyer_jpg_bgr_5d.hdf5").read_bytes())
    write_robonet(folder / "empty.hdf5", T=3, encoding="jpg", image_format="BGR", adim=5, seed=6)
    with h5py.File(folder / "empty.hdf5", "a") as f:  # no observations, no actions
        for key in ("env/state", "policy/actions"):
            del f[key]
        f["env"].create_dataset("state", data=np.zeros((0, 5), np.float32))
        f["policy"].create_dataset("actions", data=np.zeros((0, 5), np.float32))
    main(["--progress=false", f"--src={folder}", "--repo_id=local/empty", f"--root={tmp_path / 'ds'}", "--video=false"])
    out = capsys.readouterr()  # the run goes on: the good file is converted, the empty one reported
    skipped = [line for line in out.err.splitlines() if "skipped empty.hdf5" in line]
    assert len(skipped) == 1 and "no frames to convert" in skipped[0], out.err
    assert load(tmp_path / "ds", "local/empty").num_episodes == 1

    with pytest.raises(SystemExit) as e:
        main(
            [
                "--progress=false",
                f"--src={folder}",
                "--repo_id=local/narrow",
                f"--root={tmp_path / 'narrow'}",
                "--image_size=48,24",
            ]
        )
    assert e.value.code == 2
    assert "video encoding needs frames at least 32 pixels wide, got width 24" in capsys.readouterr().err
    assert not (tmp_path / "narrow").exists()


# ---------------------------------------------------------------------------------------------
# Input checks: a file that cannot become a sound dataset is skipped with the reason, the rest converts


def convert_with_crafted(robonet, tmp_path, crafted, good="sawyer_jpg_bgr_5d.hdf5"):
    """convert() on a folder of one good file plus crafted copies: ``crafted`` = {name: (source, edit(f))}.

    Returns the summary, the ``skipped`` report lines and the observation states that were written.
    """
    src, _ = robonet
    folder = tmp_path / "src"
    folder.mkdir()
    (folder / good).write_bytes((src / good).read_bytes())
    for name, (source, edit) in crafted.items():
        (folder / name).write_bytes((src / source).read_bytes())
        with h5py.File(folder / name, "a") as f:
            edit(f)
    lines = []
    root = tmp_path / "ds"
    summary = convert(folder, root, "local/crafted", ConvertSpec(video=False), progress=False, report=lines.append)
    states = np.asarray(load(root, "local/crafted").hf_dataset.with_format("numpy")["observation.state"])
    return summary, lines, root, states


def replace(f, key, **kwargs):
    del f[key]
    group, _, name = key.rpartition("/")
    return f[group].create_dataset(name, **kwargs)


def four_d_with_huge_low_bound(f):  # the imputed gripper would be low_bound[-1] = 1e300 (inf in float32)
    actions = f["policy/actions"][()][:, :4]
    replace(f, "policy/actions", data=actions)
    f["metadata"].attrs["low_bound"] = np.array([-0.5, -0.5, 0.0, -np.pi, 1e300])
    f["metadata"].attrs["high_bound"] = np.array([0.5, 0.5, 0.3, np.pi, 1e300])


JPG = "sawyer_jpg_bgr_5d.hdf5"
BAD_VALUES = {  # name: (source, edit, reason)
    "actions_1e300.hdf5": (
        JPG,
        lambda f: replace(f, "policy/actions", data=np.full((5, 5), 1e300)),
        "policy/actions holds values beyond ±1e6 (max 1e300): not physical units",
    ),
    "complex_states.hdf5": (
        JPG,
        lambda f: replace(f, "env/state", data=f["env/state"][()] + 0.5j),
        "env/state is complex-valued",
    ),
    "states_1e7.hdf5": (
        JPG,
        lambda f: f["env/state"].__setitem__((2, 1), 1e7),
        "env/state holds values beyond ±1e6 (max 1e7)",
    ),
    "gripper_bound_1e300.hdf5": (
        JPG,
        four_d_with_huge_low_bound,
        "metadata attr low_bound holds values beyond ±1e6 (max 1e300)",
    ),
}


def test_values_that_are_not_physical_float32_numbers_skip_the_file_and_stats_stay_finite(robonet, tmp_path):
    summary, lines, root, states = convert_with_crafted(
        robonet, tmp_path, {name: case[:2] for name, case in BAD_VALUES.items()}
    )
    reasons = {s["file"]: s["reason"] for s in summary["skipped"]}
    assert set(reasons) == set(BAD_VALUES) and summary["converted"] == 1, reasons
    for name, (_, _, reason) in BAD_VALUES.items():
        assert reason in reasons[name], (name, reasons[name])
        assert f"skipped {name}: {reasons[name]}" in lines
    stats = json.loads((root / "meta" / "stats.json").read_text())
    numbers = [np.asarray(v, dtype=np.float64) for feat in stats.values() for v in feat.values()]
    assert all(np.isfinite(v).all() for v in numbers)
    source = robonet[1][JPG]
    np.testing.assert_array_equal(states, source["state"][: source["T"] - 1])  # only the good file's states


SECRET = (np.arange(30, dtype=np.float32).reshape(6, 5) + 0.123).astype(np.float32)  # a "private" local file


def outside_data_cases(private: Path) -> dict:
    secret_bin, secret_h5 = private / "secret.bin", private / "secret.h5"
    secret_bin.write_bytes(SECRET.tobytes())
    with h5py.File(secret_h5, "w") as f:
        f.create_dataset("secret", data=SECRET)

    def external_storage(f):
        replace(f, "env/state", shape=SECRET.shape, dtype="f4", external=[(str(secret_bin), 0, SECRET.nbytes)])

    def external_link(f):
        del f["env/state"]
        f["env/state"] = h5py.ExternalLink(str(secret_h5), "/secret")

    def virtual(f):
        layout = h5py.VirtualLayout(shape=SECRET.shape, dtype="f4")
        layout[:] = h5py.VirtualSource(str(secret_h5), "secret", shape=SECRET.shape)
        del f["env/state"]
        f["env"].create_virtual_dataset("state", layout)

    def soft_link_to_external(f):
        f["misc/hidden"] = h5py.ExternalLink(str(secret_h5), "/secret")
        del f["env/state"]
        f["env/state"] = h5py.SoftLink("/misc/hidden")

    return {
        "external_storage.hdf5": (external_storage, "env/state keeps its data in external file(s)"),
        "external_link.hdf5": (external_link, "env/state is an external link"),
        "virtual.hdf5": (virtual, "env/state is a virtual dataset"),
        "soft_link_to_external.hdf5": (soft_link_to_external, "misc/hidden is an external link"),
    }


def test_data_stored_outside_the_file_is_refused_and_never_lands_in_the_dataset(robonet, tmp_path):
    private = tmp_path / "private"
    private.mkdir()
    cases = outside_data_cases(private)
    summary, lines, _, states = convert_with_crafted(
        robonet, tmp_path, {name: (JPG, edit) for name, (edit, _) in cases.items()}
    )
    reasons = {s["file"]: s["reason"] for s in summary["skipped"]}
    assert set(reasons) == set(cases) and summary["converted"] == 1, reasons
    for name, (_, reason) in cases.items():
        assert reason in reasons[name], (name, reasons[name])
        assert f"skipped {name}: {reasons[name]}" in lines
    assert not np.isin(states, SECRET).any()  # no secret value was read into the dataset


def declare(key, shape, dtype):
    return lambda f: replace(f, key, shape=shape, dtype=dtype)  # declared only: the file stays small


HUGE = {  # name: (source, edit, reason)
    "state_2e9_frames.hdf5": (
        JPG,
        declare("env/state", (2_000_000_000, 5), "f4"),
        "env/state declares shape (2000000000, 5)",
    ),
    "jpg_frame_1tib.hdf5": (
        JPG,
        declare("env/cam0_video/frame0", (2**40,), "u1"),
        "env/cam0_video/frame0 declares shape (1099511627776,)",
    ),
    "mp4_1tib.hdf5": (
        "sawyer_mp4_bgr_5d.hdf5",
        declare("env/cam0_video/frames", (2**40,), "u1"),
        "env/cam0_video/frames declares shape (1099511627776,)",
    ),
}


def test_a_small_file_declaring_huge_datasets_is_skipped_and_the_rest_converts(robonet, tmp_path, monkeypatch):
    summary, lines, _, states = convert_with_crafted(robonet, tmp_path, {name: case[:2] for name, case in HUGE.items()})
    assert all((tmp_path / "src" / name).stat().st_size < 200_000 for name in HUGE)
    reasons = {s["file"]: s["reason"] for s in summary["skipped"]}
    assert set(reasons) == set(HUGE) and summary["converted"] == 1, reasons
    for name, (_, _, reason) in HUGE.items():
        assert reason in reasons[name], (name, reasons[name])
        assert f"skipped {name}: {reasons[name]}" in lines
    assert len(states) == robonet[1][JPG]["T"] - 1

    def out_of_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 37.3 GiB")

    from lerobot_advcurio.data import robonet as module  # any allocation failure is that file's problem only

    monkeypatch.setattr(module, "_read_images", out_of_memory)
    with pytest.raises(module.RoboNetFileError, match="MemoryError: Unable to allocate"):
        module.load_trajectory(tmp_path / "src" / JPG, ConvertSpec())
