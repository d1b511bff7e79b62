"""Load ground truth and predictions, aligned per point, from SemanticKITTI folders or bags.

Two sources (doc/CONVENTIONS.md, "Data conventions" and "Output of salt label"):

- **SemanticKITTI**: ground truth ``GT_SEQ/labels/NNNNNN.label`` (uint32, semantic in the lower
  16 bits, instance in the upper 16), predictions ``RUN/semantic_kitti/sequences/00/
  presegments/NNNNNN.label`` (uint32 segment ids), paired by file name. When the ground truth
  holds non-finite points that the run dropped, the finite mask of ``GT_SEQ/velodyne`` aligns
  them.
- **Bags**: ground truth ``/gt/<name>/labels`` (``salt_msgs/PointLabels``, encoding
  ``semantic_kitti``) in the simulated bag, predictions ``/salt/labels/<name>`` (encoding
  ``segment_id``) in ``RUN/labels.mcap``, joined by ``(source_topic, source_stamp)``; the
  evaluation frame is the prediction's ``frame_index`` (all LiDARs of one frame together).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from salt_common import semantic_kitti
from salt_common import topics as graph_topics
from salt_common.bag import list_topics, read_messages
from salt_common.pointcloud import pointcloud2_to_array, xyz_of
from salt_common.transforms import pose_msg_to_matrix, pose_to_matrix, transform_points
from salt_common.typestore import stamp_to_ns

POINT_LABELS = "salt_msgs/msg/PointLabels"
BAG_SUFFIXES = (".mcap", ".db3")


class EvalInputError(RuntimeError):
    """Inputs that cannot be evaluated (missing files, misaligned frames); the message says which."""


@dataclass
class SequenceData:
    """Ground truth and prediction of a sequence, concatenated frame by frame, point-aligned.

    ``xyz`` (float32, one row per point, in one common frame: odom for SemanticKITTI runs,
    world for bags) and ``origins`` (sensor/base position per frame) are filled only when
    points were requested; rows may be non-finite.
    """

    frame: np.ndarray
    gt_label: np.ndarray
    pred_segment: np.ndarray
    frame_names: list[str]
    source: str
    xyz: np.ndarray | None = None
    origins: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return len(self.frame_names)

    def frame_slice(self, index: int) -> slice:
        """Points of frame ``index`` (frames are contiguous)."""
        bounds = np.searchsorted(self.frame, [index, index + 1])
        return slice(int(bounds[0]), int(bounds[1]))


def is_bag(path: str | Path) -> bool:
    """A single .mcap/.db3 file or a rosbag2 folder (with metadata.yaml)."""
    path = Path(path)
    return path.suffix in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def run_sequence_dir(run_dir: str | Path) -> Path:
    """The SemanticKITTI sequence folder of a ``salt label`` run (or ``run_dir`` itself)."""
    run_dir = Path(run_dir)
    for candidate in (run_dir / "semantic_kitti" / "sequences" / "00", run_dir):
        if (candidate / "presegments").is_dir() or (candidate / "labels").is_dir():
            return candidate
    raise EvalInputError(f"{run_dir}: no semantic_kitti/sequences/00/presegments (is it a salt label run?)")


def gt_sequence_dir(gt: str | Path) -> Path:
    """Accept a sequence folder, its labels/ folder, or a root with [semantic_kitti/]sequences/00."""
    gt = Path(gt)
    for candidate in (gt, gt / "sequences" / "00", gt / "semantic_kitti" / "sequences" / "00"):
        if (candidate / "labels").is_dir():
            return candidate
    if gt.is_dir() and any(gt.glob("*.label")):
        return gt.parent if gt.name == "labels" else gt
    raise EvalInputError(f"{gt}: no labels/*.label ground-truth folder found")


def _label_files(folder: Path) -> dict[str, Path]:
    return {p.stem: p for p in sorted(folder.glob("*.label"))}


def load_kitti(run_dir: str | Path, gt: str | Path, with_points: bool = False,
               pred_folder: str = "presegments", missing: str = "unlabelled") -> SequenceData:
    """Pair ``RUN/.../<pred_folder>/*.label`` with ``GT/labels/*.label`` by frame name.

    The whole uint32 is the segment id: raw ids in presegments/, and in labels/ (SemanticKITTI
    encoding, as saved by LABELER or ``salt ui``) semantic and instance together name a segment.
    Ground-truth frames without a prediction count as unlabelled (``missing="unlabelled"``,
    no points for pictures) or are left out (``missing="skip"``).
    """
    if missing not in ("unlabelled", "skip"):
        raise ValueError("missing must be 'unlabelled' or 'skip'")
    pred_seq = run_sequence_dir(run_dir)
    gt_seq = gt_sequence_dir(gt)
    gt_labels_dir = gt_seq / "labels" if (gt_seq / "labels").is_dir() else gt_seq
    pred_files = _label_files(pred_seq / pred_folder)
    gt_files = _label_files(gt_labels_dir)
    if not pred_files:
        raise EvalInputError(f"{pred_seq / pred_folder}: no .label files")
    names = [name for name in pred_files if name in gt_files]
    common = len(names)
    if missing == "unlabelled":
        names = sorted(gt_files)
    if not common:
        raise EvalInputError(f"no frame names in common between {pred_seq / pred_folder} and {gt_labels_dir}")
    warnings = []
    missing_gt = sorted(set(pred_files) - set(gt_files))
    missing_pred = sorted(set(gt_files) - set(pred_files))
    if missing_gt:
        warnings.append(f"{len(missing_gt)} predicted frames have no ground truth (skipped): {missing_gt[:5]}")
    if missing_pred:
        action = "counted as unlabelled" if missing == "unlabelled" else "skipped"
        warnings.append(f"{len(missing_pred)} ground-truth frames have no prediction ({action}): {missing_pred[:5]}")

    poses = None
    if with_points and (pred_seq / "poses.txt").is_file():
        poses = semantic_kitti.read_poses(pred_seq)
    frames, gts, preds, xyzs, origins = [], [], [], [], []
    for index, name in enumerate(names):
        gt_label = np.fromfile(gt_files[name], dtype=np.uint32)
        if name in pred_files:
            pred = np.fromfile(pred_files[name], dtype=np.uint32)
            if gt_label.size != pred.size:
                gt_label = _align_by_finite_mask(gt_seq, name, gt_label, pred.size)
        else:
            pred = np.zeros(gt_label.size, dtype=np.uint32)
        frames.append(np.full(pred.size, index, dtype=np.int64))
        gts.append(gt_label)
        preds.append(pred)
        if with_points and name not in pred_files:
            # run poses (odom) do not place ground-truth-only frames: no points for pictures
            xyzs.append(np.full((pred.size, 3), np.nan, dtype=np.float32))
            origins.append(np.zeros(3))
        elif with_points:
            pose_index = int(name) if name.isdigit() else index
            xyz, origin = _kitti_points(pred_seq, gt_seq, name, pred.size, poses, pose_index)
            xyzs.append(xyz)
            origins.append(origin)
    data = SequenceData(
        frame=np.concatenate(frames), gt_label=np.concatenate(gts), pred_segment=np.concatenate(preds),
        frame_names=names, source=f"SemanticKITTI: {pred_seq / pred_folder} vs {gt_labels_dir}",
        warnings=warnings)
    if with_points:
        data.xyz = np.concatenate(xyzs)
        data.origins = np.asarray(origins, dtype=np.float64)
    return data


def _align_by_finite_mask(gt_seq: Path, name: str, gt_label: np.ndarray, n_pred: int) -> np.ndarray:
    scan_path = gt_seq / "velodyne" / f"{name}.bin"
    if scan_path.is_file():
        scan = np.fromfile(scan_path, dtype=np.float32).reshape(-1, 4)
        if scan.shape[0] == gt_label.size:
            finite = np.isfinite(scan[:, :3]).all(axis=1)
            if int(finite.sum()) == n_pred:
                return gt_label[finite]
    raise EvalInputError(f"frame {name}: {gt_label.size} ground-truth labels but {n_pred} predicted "
                         "(and the ground-truth scan's finite points do not explain the difference)")


def _kitti_points(pred_seq: Path, gt_seq: Path, name: str, n_points: int, poses: np.ndarray | None,
                  pose_index: int) -> tuple[np.ndarray, np.ndarray]:
    """Scan points of a frame in odom (run scan + run poses), NaN rows if unavailable."""
    for seq in (pred_seq, gt_seq):
        scan_path = seq / "velodyne" / f"{name}.bin"
        if scan_path.is_file():
            scan = np.fromfile(scan_path, dtype=np.float32).reshape(-1, 4)
            if scan.shape[0] != n_points:
                scan = scan[np.isfinite(scan[:, :3]).all(axis=1)]
            if scan.shape[0] == n_points:
                pose = np.eye(4)
                if seq is pred_seq and poses is not None and 0 <= pose_index < len(poses):
                    pose = poses[pose_index]
                return transform_points(pose, np.ascontiguousarray(scan[:, :3])), pose[:3, 3].copy()
    return np.full((n_points, 3), np.nan, dtype=np.float32), np.zeros(3)


def _read_point_labels(path: Path, prefix: str, suffix: str = "") -> dict[tuple[str, int], Any]:
    """PointLabels messages of topics ``prefix...suffix`` keyed by (source topic, source stamp)."""
    topics = [t for t, kind in list_topics(path).items()
              if kind == POINT_LABELS and t.startswith(prefix) and t.endswith(suffix)]
    out: dict[tuple[str, int], Any] = {}
    for topic, _, _, msg in read_messages(path, topics):
        source = msg.source_topic or _cloud_topic_of(topic)
        stamp = stamp_to_ns(msg.source_stamp) or stamp_to_ns(msg.header.stamp)
        out[(source, stamp)] = (topic, msg)
    return out


def _cloud_topic_of(label_topic: str) -> str:
    """/gt/<name>/labels or /salt/labels/<name> -> /lidar/<name>/points."""
    parts = label_topic.strip("/").split("/")
    name = parts[1] if parts[0] == "gt" else parts[-1]
    return f"/lidar/{name}/points"


def load_bags(run_dir: str | Path, gt_bag: str | Path, with_points: bool = False,
              missing: str = "unlabelled") -> SequenceData:
    """Join ``RUN/labels.mcap`` ``/salt/labels/*`` with the GT bag's ``/gt/*/labels``.

    Ground-truth clouds the run did not label count as unlabelled predictions
    (``missing="unlabelled"``: the points still need labelling, so they cost quality), or
    are left out (``missing="skip"``). A missing cloud joins the run frame that labelled
    the other clouds of its ground-truth frame, else a frame of its own.
    """
    if missing not in ("unlabelled", "skip"):
        raise ValueError("missing must be 'unlabelled' or 'skip'")
    run_dir = Path(run_dir)
    pred_bag = run_dir / "labels.mcap" if run_dir.is_dir() else run_dir
    if not pred_bag.exists():
        raise EvalInputError(f"{pred_bag}: no labels.mcap in the run folder")
    gt_bag = Path(gt_bag)
    preds = _read_point_labels(pred_bag, graph_topics.LIDAR_LABELS_PREFIX)
    gts = _read_point_labels(gt_bag, "/gt/", "/labels")
    if not preds:
        raise EvalInputError(f"{pred_bag}: no /salt/labels/* PointLabels messages")
    if not gts:
        raise EvalInputError(f"{gt_bag}: no /gt/*/labels PointLabels messages")
    warnings = []
    joined_keys = [key for key in preds if key in gts]
    if len(preds) > len(joined_keys):
        warnings.append(f"{len(preds) - len(joined_keys)} predicted clouds have no ground truth with the same "
                        "(topic, stamp); skipped")
    if not joined_keys:
        raise EvalInputError("no prediction matches a ground-truth cloud by (source_topic, source_stamp)")
    encodings = {preds[key][1].encoding for key in joined_keys}
    if encodings - {"segment_id"}:
        warnings.append(f"prediction encodings {sorted(encodings)}: the whole uint32 is used as segment id")
    gt_encodings = {gts[key][1].encoding for key in joined_keys}
    if gt_encodings - {"semantic_kitti"}:
        warnings.append(f"ground-truth encodings {sorted(gt_encodings)}, expected semantic_kitti")

    # Evaluation frames: the run's frame_index; a cloud the run missed goes with its GT frame.
    run_frame_of_gt_frame = {gts[key][1].frame_index: preds[key][1].frame_index for key in joined_keys}
    entries: list[tuple[tuple[str, int], str, int]] = []  # (frame key, topic, stamp)
    missed_points = 0
    for key, (_, gt_msg) in gts.items():
        if key in preds:
            entries.append((("run", preds[key][1].frame_index), *key))
        elif missing == "unlabelled":
            run_frame = run_frame_of_gt_frame.get(gt_msg.frame_index)
            frame_key = ("run", run_frame) if run_frame is not None else ("gt", gt_msg.frame_index)
            entries.append((frame_key, *key))
            missed_points += len(gt_msg.labels)
    n_missed = len(gts) - len(joined_keys)
    if n_missed:
        action = (f"counted as unlabelled ({missed_points:,} points)" if missing == "unlabelled" else "skipped")
        warnings.append(f"{n_missed} ground-truth clouds were not labelled by the run; {action}")
    first_stamp: dict[tuple[str, int], int] = {}
    for frame_key, _, stamp in entries:
        first_stamp[frame_key] = min(stamp, first_stamp.get(frame_key, stamp))
    frame_keys = sorted(first_stamp, key=lambda k: (first_stamp[k], k))
    dense = {k: i for i, k in enumerate(frame_keys)}
    entries.sort(key=lambda e: (dense[e[0]], e[1], e[2]))

    frames, gt_parts, pred_parts = [], [], []
    for frame_key, topic, stamp in entries:
        gt_label = np.asarray(gts[(topic, stamp)][1].labels, dtype=np.uint32)
        if (topic, stamp) in preds:
            pred = np.asarray(preds[(topic, stamp)][1].labels, dtype=np.uint32)
        else:
            pred = np.zeros(gt_label.size, dtype=np.uint32)
        if pred.size != gt_label.size:
            raise EvalInputError(f"{topic} @ {stamp}: {pred.size} predicted labels, {gt_label.size} ground truth "
                                 "(was the bag regenerated after the run? run `salt label` again)")
        frames.append(np.full(pred.size, dense[frame_key], dtype=np.int64))
        gt_parts.append(gt_label)
        pred_parts.append(pred)
    names = [f"{index:06d}" if kind == "run" else f"gt-{index:06d}" for kind, index in frame_keys]
    data = SequenceData(
        frame=np.concatenate(frames), gt_label=np.concatenate(gt_parts),
        pred_segment=np.concatenate(pred_parts), frame_names=names,
        source=f"bags: {pred_bag} vs {gt_bag}", warnings=warnings)
    if with_points:
        placed = [(dense[frame_key], topic, stamp) for frame_key, topic, stamp in entries]
        sizes = [part.size for part in pred_parts]
        data.xyz, data.origins = _bag_points(gt_bag, pred_bag, placed, sizes, len(frame_keys), warnings)
    return data


def _bag_points(gt_bag: Path, pred_bag: Path, joined: list[tuple[int, str, int]], sizes: list[int],
                n_frames: int, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points of the clouds ``(dense frame, topic, stamp)`` in world (tf_static, /gt/pose)."""
    wanted = {(t, s) for _, t, s in joined}
    cloud_topics = sorted({t for _, t, _ in joined})
    # The simulated bag has the clouds; a run's labels.mcap repeats them as a fallback.
    bag = gt_bag if set(cloud_topics) <= set(list_topics(gt_bag)) else pred_bag
    clouds: dict[tuple[str, int], tuple[np.ndarray, str]] = {}
    extrinsics: dict[str, np.ndarray] = {}
    pose_stamps: list[int] = []
    pose_mats: list[np.ndarray] = []
    available = list_topics(bag)
    topics = [t for t in cloud_topics + ["/tf_static", "/gt/pose"] if t in available]
    for topic, _, _, msg in read_messages(bag, topics):
        if topic == "/tf_static":
            for tf in msg.transforms:
                tr, q = tf.transform.translation, tf.transform.rotation
                extrinsics[tf.child_frame_id] = pose_to_matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))
        elif topic == "/gt/pose":
            pose_stamps.append(stamp_to_ns(msg.header.stamp))
            pose_mats.append(pose_msg_to_matrix(msg.pose))
        else:
            key = (topic, stamp_to_ns(msg.header.stamp))
            if key in wanted:
                clouds[key] = (xyz_of(pointcloud2_to_array(msg, topic), topic), msg.header.frame_id)
    if not pose_stamps:
        warnings.append("no /gt/pose in the ground-truth bag: pictures are in base_link per frame")
    stamps = np.asarray(pose_stamps, dtype=np.int64)
    order = np.argsort(stamps)
    stamps = stamps[order]
    pose_mats = [pose_mats[i] for i in order]
    parts, origins = [], np.zeros((n_frames, 3))
    for (frame_index, topic, stamp), n_points in zip(joined, sizes, strict=True):
        entry = clouds.get((topic, stamp))
        if entry is None or entry[0].shape[0] != n_points:
            warnings.append(f"cloud {topic} @ {stamp} missing or of another size: no points for pictures")
            parts.append(np.full((n_points, 3), np.nan, dtype=np.float32))
            continue
        xyz, frame_id = entry
        world = np.eye(4)
        if stamps.size:
            i = int(np.clip(np.searchsorted(stamps, stamp), 0, stamps.size - 1))
            if i > 0 and abs(stamps[i - 1] - stamp) < abs(stamps[i] - stamp):
                i -= 1
            world = pose_mats[i]
        parts.append(transform_points(world @ extrinsics.get(frame_id, np.eye(4)), xyz))
        origins[frame_index] = world[:3, 3]
    return np.concatenate(parts), origins


def load_run(run_dir: str | Path, with_points: bool = True,
             pred_folder: str = "presegments") -> SequenceData:
    """Predictions of a run alone (ground truth all 0), for a report without ground truth."""
    pred_seq = run_sequence_dir(run_dir)
    pred_files = _label_files(pred_seq / pred_folder)
    if not pred_files:
        raise EvalInputError(f"{pred_seq / pred_folder}: no .label files")
    poses = semantic_kitti.read_poses(pred_seq) if with_points and (pred_seq / "poses.txt").is_file() else None
    frames, preds, xyzs, origins = [], [], [], []
    for index, (name, path) in enumerate(pred_files.items()):
        pred = np.fromfile(path, dtype=np.uint32)
        frames.append(np.full(pred.size, index, dtype=np.int64))
        preds.append(pred)
        if with_points:
            xyz, origin = _kitti_points(pred_seq, pred_seq, name, pred.size, poses,
                                        int(name) if name.isdigit() else index)
            xyzs.append(xyz)
            origins.append(origin)
    pred_all = np.concatenate(preds)
    data = SequenceData(frame=np.concatenate(frames), gt_label=np.zeros_like(pred_all), pred_segment=pred_all,
                        frame_names=list(pred_files),
                        source=f"SemanticKITTI: {pred_seq / pred_folder} (no ground truth)")
    if with_points:
        data.xyz = np.concatenate(xyzs)
        data.origins = np.asarray(origins, dtype=np.float64)
    return data


def load(run_dir: str | Path, gt: str | Path, with_points: bool = False,
         pred_folder: str = "presegments", missing: str = "unlabelled") -> SequenceData:
    """Bags when ``gt`` is a bag, else SemanticKITTI folders."""
    gt = Path(gt)
    if not gt.exists():
        raise EvalInputError(f"ground truth not found: {gt}")
    if is_bag(gt):
        return load_bags(run_dir, gt, with_points=with_points, missing=missing)
    return load_kitti(run_dir, gt, with_points=with_points, pred_folder=pred_folder, missing=missing)
