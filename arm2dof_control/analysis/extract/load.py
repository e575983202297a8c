"""Reading bags into runs: :func:`load_run` opens a bag file or a ``ros2 bag record``
folder with :class:`~arm2dof_control.bag.BagReader` and streams the raw messages of the
topics used into :func:`~arm2dof_control.analysis.extract.stream.extract_run`."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from arm2dof_control.analysis.extract.run import (
    EXPECTED_TYPES,
    JOINT_STATE,
    JOINTS,
    TOPIC_COMMAND,
    TOPIC_EFFORT,
    TOPIC_JOINT_STATES,
    TOPIC_TRAJECTORY,
    ExtractError,
    Run,
)
from arm2dof_control.analysis.extract.stream import extract_run
from arm2dof_control.progress import Progress


def _lost_text(trunc: Any) -> str:
    """One line on what a crash-truncated bag lost (from ``BagReader.truncated``)."""
    if isinstance(trunc, str):
        return trunc
    lost = getattr(trunc, "lost_bytes", None)
    size = getattr(trunc, "file_size", None)
    torn = getattr(trunc, "torn_chunk_messages", None)
    reason = getattr(trunc, "reason", "")
    text = f"{lost} of {size} bytes lost"
    if torn:
        text += f", at least {torn} messages in the torn chunk"
    return f"{text} ({reason})" if reason else text


def _open(path: Path) -> Any:
    """A :class:`arm2dof_control.bag.BagReader`, errors as :class:`ExtractError`."""
    from arm2dof_control import bag

    try:
        return bag.BagReader(path, allow_empty=True)
    except bag.BagError as exc:
        raise ExtractError(f"{path}: {exc}") from exc
    except (OSError, ValueError) as exc:
        raise ExtractError(f"{path}: not a readable MCAP bag ({exc})") from exc


def _wanted_topics(reader: Any, name: str) -> list[str]:
    """Topics to decode; checks types (and decodability) before reading any message."""
    wanted: list[str] = []
    for topic, info in reader.topics.items():
        want = EXPECTED_TYPES.get(topic)
        if want is not None and info.type_name != want:
            raise ExtractError(
                f"{name}: topic {topic} has unknown schema {info.type_name!r} (expected {want})"
            )
        sample_like = want is None and info.type_name == JOINT_STATE
        if (want is not None or sample_like) and info.message_count > 0:
            if not info.decodable:
                raise ExtractError(
                    f"{name}: topic {topic} has unknown schema {info.type_name!r} "
                    f"(encoding {info.message_encoding!r}, cannot decode)"
                )
            wanted.append(topic)
    traj = reader.topics.get(TOPIC_TRAJECTORY)
    if traj is not None and traj.message_count > 0 and traj.message_encoding == "cdr":
        wanted.append(TOPIC_TRAJECTORY)  # decoded from the bag's own schema (_decoder)
    if TOPIC_COMMAND in wanted and TOPIC_EFFORT in wanted:
        wanted.remove(TOPIC_EFFORT)  # the stamped copy carries the same torque, exactly placed
    return wanted


#: Bags at least this big (bytes, all files of a folder; a 10 s demo bag has about 4 MB)
#: show progress while they are read, in messages (``load_run(progress=True)``).
PROGRESS_BAG_BYTES = 50_000_000
#: Messages read between two progress updates.
PROGRESS_MESSAGES = 20_000


def _bag_bytes(path: Path) -> int:
    """Size of a bag file, or of every file in a bag folder."""
    if path.is_dir():
        return sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    return path.stat().st_size


def _counted(messages: Iterable[Any], bar: Progress) -> Iterator[Any]:
    """``messages`` as they are, counted onto ``bar`` every :data:`PROGRESS_MESSAGES`."""
    n = 0
    for n, msg in enumerate(messages, 1):
        if n % PROGRESS_MESSAGES == 0:
            bar.set(n)
        yield msg
    bar.set(n)


def _trajectory_decoder(reader: Any) -> tuple[Any, str]:
    """A decoder of the bag's ``~/joint_trajectory`` from its own schema, and "" (or None
    and a note why not)."""
    from arm2dof_control.bag import cdr

    info = reader.topics.get(TOPIC_TRAJECTORY)
    if info is None or not info.message_count:
        return None, ""
    try:
        return cdr.schema_decoder(info.type_name, info.definition), ""
    except cdr.CdrError as exc:
        return None, f"{TOPIC_TRAJECTORY} left out: {exc}"


def run_name(path: str | Path) -> str:
    """Default run name: the bag file's stem or the bag folder's name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def load_run(
    path: str | Path,
    label: str | None = None,
    joints: tuple[str, str] = JOINTS,
    progress: bool = False,
) -> Run:
    """Read one bag (an ``.mcap`` file or a ``ros2 bag record`` folder) into a :class:`Run`.

    ``progress``: show the messages read (:mod:`arm2dof_control.progress`, on stderr) if the
    bag has at least :data:`PROGRESS_BAG_BYTES`.

    Raises :class:`ExtractError` (one line) for a missing file, a file that is not an MCAP
    bag, an empty bag, no JointState topic or an unexpected schema on a topic it reads.
    A crash-truncated bag is read up to its last intact chunk; ``Run.lost`` says what was
    lost.
    """
    from arm2dof_control import bag

    p = Path(path)
    if not p.exists():
        raise ExtractError(f"{p}: no such file or directory")
    name = label or run_name(p)
    reader = _open(p)
    try:
        if reader.message_count == 0:
            raise ExtractError(f"{name}: the bag holds no messages")
        wanted = _wanted_topics(reader, name)
        if not any(reader.topics[t].type_name == JOINT_STATE for t in wanted):
            raise ExtractError(f"{name}: no JointState topic (need {TOPIC_JOINT_STATES})")
        messages: Iterable[Any] = reader.messages(wanted, raw=True)
        size = _bag_bytes(p) if progress else 0
        bar = None
        if progress and size >= PROGRESS_BAG_BYTES:
            total = sum(reader.topics[t].message_count for t in wanted)
            bar = Progress(total, f"reading {name} ({size / 1e6:.0f} MB)", "messages")
            messages = _counted(messages, bar)
        decoder, why = _trajectory_decoder(reader)
        try:
            run = extract_run(
                messages,
                name=name,
                path=str(p),
                label=label,
                joints=joints,
                trajectory_decoder=decoder,
            )
        except bag.BagError as exc:
            raise ExtractError(f"{name}: {exc}") from exc
        finally:
            if bar is not None:
                bar.close()
        if why:
            run.notes.append(why)
        run.topics = {t: i.type_name for t, i in reader.topics.items()}
        run.counts = {t: i.message_count for t, i in reader.topics.items()}
        if reader.truncated is not None:
            run.lost = _lost_text(reader.truncated)
            run.notes.append(f"truncated bag: {run.lost}")
            run.warnings.append(
                f"truncated bag (read up to its last whole chunk): {run.lost}; "
                "`arm2dof bag recover` makes a complete copy"
            )
        run.warnings += bag_warnings(reader.metadata)
        run.notes += [w for w in run.warnings if not w.startswith("truncated bag")]
    finally:
        reader.close()
    return run


def bag_warnings(metadata: dict[str, dict[str, str]]) -> list[str]:
    """What a bag's own metadata records say is missing from it: an early end (write error,
    recovery) and, per topic, messages missing against the publisher's sequence."""
    from arm2dof_control import bag
    from arm2dof_control.bag import sequence

    out = []
    cut = metadata.get(bag.TRUNCATION_METADATA)
    if cut is not None:
        lost = cut.get("lost_messages")
        extra = f", {lost} messages lost" if lost not in (None, "0") else ""
        out.append(f"the bag ends early ({cut.get('reason', 'no reason given')}{extra})")
    counts = sequence.decode(metadata.get(sequence.METADATA, {}))
    for topic, c in sorted(sequence.incomplete(counts).items()):
        out.append(f"{topic}: messages missing: {c.describe()}")
    return out


def load_runs(
    paths: Sequence[str | Path],
    labels: Sequence[str] | None = None,
    joints: tuple[str, str] = JOINTS,
    progress: bool = False,
) -> list[Run]:
    """:func:`load_run` for each path; run names made unique with a ``#k`` suffix."""
    labels = list(labels or [])
    if len(labels) > len(paths):
        raise ExtractError(f"{len(labels)} labels for {len(paths)} bags")
    runs: list[Run] = []
    seen: Counter[str] = Counter()
    for i, p in enumerate(paths):
        run = load_run(p, labels[i] if i < len(labels) else None, joints, progress)
        seen[run.name] += 1
        if seen[run.name] > 1:
            run.name = f"{run.name}#{seen[run.name]}"
        runs.append(run)
    return runs
