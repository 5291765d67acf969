"""Checks of user inputs at the CLI boundaries, so a bad input fails at once with one message naming the file,
task or feature, before anything is trained or written.

    check_dataset_root(root)                     local LeRobotDataset: meta/info.json, tasks, episodes, every data
                                                 parquet (its actions finite and in [-1, 1]) and every video file
                                                 the episodes point at (holding their frames); no root offline
    check_dataset_matches_env(root, env_cfg)     the dataset's task / state / action (/ image) shapes vs the env's
    check_policy_matches_env(policy_cfg, env_cfg) a trained policy's input/output shapes vs the env's
    check_made_policy_matches_env(policy_cfg, env_cfg) the same for the policy LeRobot made, named by its origin

Used by `lerobot-gcvrl-train` (online/loop.py), `lerobot-gcvrl-eval`, and by LeRobot's own `lerobot-train` /
`lerobot-eval` through lerobot_hooks.py and the env config (envs/configs.py).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import av
import numpy as np
import pyarrow.parquet as pq
from huggingface_hub import constants as hf_constants
from lerobot.envs.utils import env_to_policy_features
from lerobot.utils.constants import HF_LEROBOT_HOME

from lerobot_gcvrl.errors import DatasetError, FeatureMismatchError
from lerobot_gcvrl.features import (
    ACTION_KEY,
    ENV_GOAL_KEY,
    ENV_IMAGE_KEY,
    ENV_STATE_KEY,
    EPISODE_INDEX_KEY,
    FRAME_INDEX_KEY,
    GOAL_KEY,
    IMAGE_KEY,
    SIM_STATE_KEY,
    STATE_KEY,
)
from lerobot_gcvrl.task_table import task_of_sizes


def _offline() -> bool:
    if hf_constants.HF_HUB_OFFLINE:
        return True
    return os.environ.get("HF_HUB_OFFLINE", "").strip().lower() in ("1", "true", "yes", "on")


# ------------------------------------------------------------------------------------------------ datasets
def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise DatasetError(f"{path} is missing: {what}.")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path} is damaged (not valid JSON: {exc}).") from exc


def _parquet_metadata(path: Path):
    if not path.is_file():
        raise DatasetError(f"{path} is missing.")
    try:
        return pq.read_metadata(path)
    except Exception as exc:  # truncated files lose their footer: ArrowInvalid "Parquet magic bytes not found"
        raise DatasetError(f"{path} is damaged (unreadable parquet: {exc}).") from exc


def _check_video(path: Path, key: str, frames_needed: int = 0) -> None:
    """The file opens, holds a video stream, and holds the frames the episodes point at (to_timestamp x fps): a
    truncated mp4 keeps its moov atom (written first) and opens fine, and LeRobot's decoder then dies at the first
    batch naming no file. Demuxing counts the packets that are really there and decodes nothing."""
    if not path.is_file():
        raise DatasetError(f"{path} is missing (video of feature {key!r}).")
    if path.stat().st_size == 0:
        raise DatasetError(f"{path} is empty (video of feature {key!r}).")
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise DatasetError(f"{path} holds no video stream (feature {key!r}).")
            stream = container.streams.video[0]
            listed = stream.frames  # the container's frame count (0 where the format does not store one)
            present = sum(1 for packet in container.demux(stream) if packet.size)
    except DatasetError:
        raise
    except Exception as exc:
        raise DatasetError(f"{path} is damaged (unreadable video of feature {key!r}: {exc}).") from exc
    have = min(listed, present) if listed else present
    if have < frames_needed:
        raise DatasetError(
            f"{path} is truncated: it holds {have} frames (its header lists {listed}) but the episodes in "
            f"meta/episodes need {frames_needed} (video of feature {key!r}). Copy the file again from the source, or "
            "re-record the dataset.")


# gcvrl_tdmpc's actions are its tanh policy's, in [-1, 1] (ACTION normalization IDENTITY), and the Adroit env refuses
# others: a dataset outside that (plus float round-off) trains toward actions it can never take.
ACTION_LIMIT = 1.0 + 1e-6


def _check_actions(path: Path) -> None:
    """NaN/inf or out-of-range actions (lerobot-train would step on NaN losses, or silently learn clipped targets):
    the data file, episode and frame of the first one are named."""
    if ACTION_KEY not in pq.read_schema(path).names:
        return
    try:
        table = pq.read_table(path, columns=[ACTION_KEY, EPISODE_INDEX_KEY, FRAME_INDEX_KEY])
        column = table.column(ACTION_KEY).combine_chunks()
        actions = np.asarray(column.flatten().to_numpy(zero_copy_only=False), np.float64).reshape(len(column), -1)
    except Exception as exc:
        raise DatasetError(f"{path} is damaged (its action column does not read: {exc}).") from exc
    bad = ~np.isfinite(actions) | (np.abs(actions) > ACTION_LIMIT)
    rows = np.flatnonzero(bad.any(axis=1))
    if not len(rows):
        return
    row, dim = rows[0], int(np.flatnonzero(bad[rows[0]])[0])
    episodes = table.column(EPISODE_INDEX_KEY).to_numpy()
    frame = int(table.column(FRAME_INDEX_KEY).to_numpy()[row])
    what = " or ".join(kind for kind, found in (("NaN/inf", ~np.isfinite(actions[rows])),
                                                 ("outside [-1, 1]", np.abs(actions[rows]) > ACTION_LIMIT))
                       if found.any())
    raise DatasetError(
        f"{path}: episode {int(episodes[row])}, frame {frame} has action[{dim}] = {actions[row, dim]:g} "
        f"({len(rows)} frames in {len(set(episodes[rows].tolist()))} episode(s) have actions {what}). gcvrl_tdmpc "
        "learns actions in [-1, 1] and stops on NaN/inf: fix or drop those episodes (actions of another scale: "
        "rescale them to [-1, 1]).")


def _files_of_episodes(root: Path, info: dict, episode_files: list[Path]) -> tuple[set[Path], dict]:
    """The data parquets and the videos (-> (feature, frames the episodes need)) that meta/episodes points at."""
    video_keys = [k for k, ft in info["features"].items() if ft.get("dtype") == "video"]
    fps = float(info.get("fps") or 0)
    data_files: set[Path] = set()
    video_files: dict[Path, tuple[str, int]] = {}
    for ep_file in episode_files:
        _parquet_metadata(ep_file)
        columns = ["data/chunk_index", "data/file_index"]
        for key in video_keys:
            columns += [f"videos/{key}/chunk_index", f"videos/{key}/file_index"]
        try:
            names = set(pq.read_schema(ep_file).names)
            ends = [f"videos/{key}/to_timestamp" for key in video_keys if f"videos/{key}/to_timestamp" in names]
            table = pq.read_table(ep_file, columns=columns + ends).to_pydict()
        except Exception as exc:
            raise DatasetError(f"{ep_file} is damaged or lacks the file columns {columns}: {exc}") from exc
        for chunk, file in zip(table["data/chunk_index"], table["data/file_index"]):
            data_files.add(root / info["data_path"].format(chunk_index=chunk, file_index=file))
        for key in video_keys:
            files = zip(table[f"videos/{key}/chunk_index"], table[f"videos/{key}/file_index"])
            for i, (chunk, file) in enumerate(files):
                path = root / info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
                end = table.get(f"videos/{key}/to_timestamp", [None] * (i + 1))[i] or 0.0
                need = max(video_files.get(path, (key, 0))[1], round(end * fps))  # frames 0 .. to_timestamp x fps - 1
                video_files[path] = (key, need)
    return data_files, video_files


def _default_root_offline(repo_id: str | None) -> None:
    """No --dataset.root while offline: LeRobot looks in $HF_LEROBOT_HOME/<repo_id> and the hub cache, then tries to
    download, which ends in OfflineModeIsEnabled naming no flag."""
    if not repo_id or not _offline():
        return
    local = [HF_LEROBOT_HOME / repo_id, HF_LEROBOT_HOME / "hub" / f"datasets--{repo_id.replace('/', '--')}"]
    if not any(p.exists() for p in local):
        raise DatasetError(
            f"No --dataset.root given and offline (HF_HUB_OFFLINE=1): the hub dataset {repo_id!r} cannot be "
            f"downloaded and is not in {local[0]}. Pass --dataset.root=<a local LeRobotDataset folder> (e.g. "
            "datasets/gcvrl_adroit_door), or go online.")


def check_dataset_root(root: str | Path | None, repo_id: str | None = None) -> dict | None:
    """Check a local LeRobotDataset folder before LeRobot opens it and return its info.json.

    LeRobot treats a missing or incomplete root as "download from the hub", which offline ends in
    `OfflineModeIsEnabled` whatever the local problem was, and a truncated parquet gives a raw
    `DatasetGenerationError`. Here each problem names its file: info/tasks/episodes metadata, every data parquet
    (and its actions: finite, in [-1, 1]) and every video (its frames cover the episodes). `root=None` (a hub
    dataset: refused offline unless cached) and a root that does not exist yet while online (LeRobot downloads
    into it) are left to LeRobot.
    """
    if root is None:
        _default_root_offline(repo_id)
        return None
    root = Path(root).expanduser()
    if not root.exists():
        if _offline():
            raise DatasetError(
                f"Dataset root {root} does not exist. --dataset.root must be a local LeRobotDataset folder "
                f"(meta/info.json, data/, videos/); offline (HF_HUB_OFFLINE=1) it cannot be downloaded"
                f"{f' from the hub repo {repo_id!r}' if repo_id else ''}.")
        return None
    if not root.is_dir():
        raise DatasetError(f"Dataset root {root} is not a folder.")
    info = _read_json(root / "meta" / "info.json", "every LeRobotDataset has one; is --dataset.root the folder "
                                                   "that holds meta/, data/ and videos/?")
    features = info.get("features")
    if not isinstance(features, dict) or not features:
        raise DatasetError(f"{root / 'meta' / 'info.json'} lists no features.")
    _parquet_metadata(root / "meta" / "tasks.parquet")
    episode_files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not episode_files:
        raise DatasetError(f"{root / 'meta' / 'episodes'} holds no episode metadata (meta/episodes/*/*.parquet).")
    data_files, video_files = _files_of_episodes(root, info, episode_files)
    for path in sorted(data_files):
        _parquet_metadata(path)
        _check_actions(path)
    for path, (key, frames_needed) in sorted(video_files.items()):
        _check_video(path, key, frames_needed)
    return info


# ------------------------------------------------------------------------------------------------ features
def _task_of_shapes(state: tuple | None, action: tuple | None) -> str | None:
    if state is None or action is None or len(state) != 1 or len(action) != 1:
        return None
    return task_of_sizes(state[0], action[0])


def dataset_task(root: str | Path) -> str | None:
    """The Adroit task a dataset was recorded on (meta/gcvrl_demos.json), if it says."""
    path = Path(root) / "meta" / "gcvrl_demos.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text()).get("task")
    except (OSError, json.JSONDecodeError):
        return None


def _shape(ft) -> tuple | None:
    if ft is None:
        return None
    return tuple(ft["shape"] if isinstance(ft, dict) else ft.shape)


def _hwc_to_chw(shape: tuple | None) -> tuple | None:
    return None if shape is None or len(shape) != 3 else (shape[2], shape[0], shape[1])


def check_dataset_matches_env(root: str | Path, env_cfg, info: dict | None = None, check_images: bool = False,
                              sim_state_size: int | None = None) -> None:
    """The dataset at `root` must be data of the env's task: same state and action sizes (and sim-state size when
    given, and image shapes when `check_images`, i.e. when the policy is built from the dataset's images as in
    lerobot-train; lerobot-gcvrl-train re-renders the demos at the env's size)."""
    root = Path(root)
    if info is None:
        info = _read_json(root / "meta" / "info.json", "every LeRobotDataset has one")
    feats = info["features"]
    env_task = env_cfg.task
    env_feats = {STATE_KEY: _shape(env_cfg.features[ENV_STATE_KEY]),
                 ACTION_KEY: _shape(env_cfg.features[ACTION_KEY])}
    if check_images:
        env_feats[IMAGE_KEY] = _shape(env_cfg.features[ENV_IMAGE_KEY])
        if GOAL_KEY in feats:
            env_feats[GOAL_KEY] = _shape(env_cfg.features[ENV_GOAL_KEY])
    mismatched = []
    for key, env_shape in env_feats.items():
        ds_shape = _shape(feats.get(key))
        if ds_shape is None:
            raise FeatureMismatchError(f"Dataset {root} has no {key!r} feature, which the {env_task} env "
                                       f"provides with shape {env_shape}.")
        if ds_shape != env_shape:
            mismatched.append(f"{key} has shape {ds_shape} in the dataset but {env_shape} in the {env_task} env")
    if sim_state_size is not None and SIM_STATE_KEY in feats and _shape(feats[SIM_STATE_KEY]) != (sim_state_size,):
        mismatched.append(f"{SIM_STATE_KEY} has shape {_shape(feats[SIM_STATE_KEY])} in the dataset but "
                          f"({sim_state_size},) in the {env_task} env")
    recorded = dataset_task(root)
    data_task = recorded or _task_of_shapes(_shape(feats.get(STATE_KEY)), _shape(feats.get(ACTION_KEY)))
    if (recorded is not None and recorded != env_task) or mismatched:
        detail = "; ".join(mismatched) if mismatched else "the feature shapes agree but the recorded task differs"
        if data_task and data_task != env_task:
            origin = "meta/gcvrl_demos.json" if recorded else "by its state/action sizes"
            raise FeatureMismatchError(f"Dataset {root} holds {data_task} data ({origin}) but --env.task={env_task}: "
                                       f"{detail}. Use the {env_task} dataset or --env.task={data_task}.")
        if check_images and IMAGE_KEY in feats and any(m.startswith((IMAGE_KEY, GOAL_KEY)) for m in mismatched):
            hint = (f"Pass --env.image_size={_shape(feats[IMAGE_KEY])[0]} (the dataset's image size; the policy is "
                    "built from the dataset's features and evaluated in the env).")
        else:
            hint = "Check --dataset.root and --env.task."
        raise FeatureMismatchError(f"Dataset {root} does not fit the {env_task} env (--env.task={env_task}, "
                                   f"--env.image_size={env_cfg.image_size}): {detail}. {hint}")


def check_policy_matches_env(policy_cfg, env_cfg, source: str = "The policy") -> None:
    """A trained policy's feature shapes (its config.json) must be what the env gives and takes."""
    env_feats = env_to_policy_features(env_cfg)
    trained = {**(policy_cfg.input_features or {}), **(policy_cfg.output_features or {})}
    diffs, hints = [], []
    for key, ft in env_feats.items():
        if key not in trained:
            continue
        want, have = tuple(trained[key].shape), tuple(ft.shape)
        if want == have:
            continue
        diffs.append(f"{key}: trained {want}, env gives {have}")
        if len(want) == 3:
            hint = f"--env.image_size={want[-1]}"
        else:
            size = {"state_dim" if key == STATE_KEY else "action_dim": want[0]} if len(want) == 1 else None
            task = task_of_sizes(**size) if size else None
            hint = f"--env.task={task}" if task else "--env.task=<the task it was trained on>"
        if hint not in hints:
            hints.append(hint)
    if diffs:
        raise FeatureMismatchError(
            f"{source} was trained on other inputs than this env (task {env_cfg.task}, image_size "
            f"{getattr(env_cfg, 'image_size', None)}) gives: {'; '.join(diffs)}. Pass the env options it was trained with "
            f"({' '.join(hints)}).")


def check_made_policy_matches_env(policy_cfg, env_cfg) -> None:
    """check_policy_matches_env for the policy that LeRobot made to run in this env (lerobot-train: from the dataset;
    lerobot-eval: from --policy.path), named by where it came from. A policy without input features is left alone."""
    if not policy_cfg.input_features:
        return
    meta = getattr(policy_cfg, "_runtime_dataset_meta", None)  # set by LeRobot's make_policy(ds_meta=...)
    if meta is not None:
        source = f"The policy (built from dataset {getattr(meta, 'root', '?')})"
    elif policy_cfg.pretrained_path:
        source = f"The policy {policy_cfg.pretrained_path}"
    else:
        source = "The policy"
    check_policy_matches_env(policy_cfg, env_cfg, source)
