"""`swarm recover IN.mcap -o OUT.mcap`: rewrite a cut-off recording as a valid, indexed file.

A run recorded in segments (IN.mcap, IN.seg2.mcap, ...: a supervisor restarted) becomes one
file: every segment's messages in turn, one channel per key.

A recorder killed mid-run leaves no summary and maybe half a chunk. Everything up to the last
complete chunk is read (swarm/recording.py) and written again with mcap's Writer: same
schemas, channels, metadata and messages (log times, sequences), new chunks, indexes and
summary. The output goes to a temporary file renamed into place, so IN may equal OUT.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap import records as mr
from mcap.writer import CompressionType, Writer

from swarm.errors import InputError
from swarm.recording import ReadEnd, check_file, records, segments


@dataclass
class Recovered:
    messages: int = 0
    channels: int = 0
    dropped: int = 0  # messages on a channel whose record was lost
    first: int | None = None  # ns, log times kept
    last: int | None = None
    complete: bool = False  # the input had its footer: nothing was cut off
    error: str | None = None  # how the input ended, if cut off
    segments: int = 1  # files read (IN and the segments after it)
    cut: int = 0  # segments without their footer


def recover(src: str | Path, dst: str | Path) -> Recovered:
    src, dst = check_file(src), Path(dst)
    if dst.is_dir():
        raise InputError(f"-o: {dst} is a directory")
    tmp = dst.with_name(f".{dst.name}.recover-{os.getpid()}")
    out, files = Recovered(), segments(src)
    out.segments = len(files)
    by_topic: dict[str, int] = {}  # one channel per key over all segments
    metadata: set[str] = set()
    try:
        with open(tmp, "wb") as f:
            w: Writer | None = None
            for seg in files:
                end = ReadEnd()
                w = _copy(seg, records(seg, end), f, w, by_topic, metadata, out)
                out.cut += not end.complete
                if out.error is None and not end.complete:
                    out.error = end.error or "no footer"
            if w is None:
                raise InputError(f"{src}: not even an MCAP header survived")
            w.finish()
        os.replace(tmp, dst)
    finally:
        if tmp.exists():
            tmp.unlink()
    out.channels, out.complete = len(by_topic), out.cut == 0
    return out


def _copy(src: Path, recs, f, w: Writer | None, by_topic: dict[str, int], metadata: set[str],
          out: Recovered) -> Writer | None:
    """One file's records into the writer (started at the first header); ids mapped anew."""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    seen_header = False
    for rec in recs:
        if isinstance(rec, mr.Header):
            seen_header = True
            if w is None:
                w = Writer(f, compression=CompressionType.ZSTD)
                w.start(profile=rec.profile, library=rec.library or "swarm recover")
        elif w is None or not seen_header:
            raise InputError(f"{src}: no MCAP header record")
        elif isinstance(rec, mr.Schema) and rec.id not in schemas:
            schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, mr.Channel) and rec.id not in channels:
            if rec.topic not in by_topic:
                by_topic[rec.topic] = w.register_channel(rec.topic, rec.message_encoding,
                                                         schemas.get(rec.schema_id, 0), rec.metadata)
            channels[rec.id] = by_topic[rec.topic]
        elif isinstance(rec, mr.Message):
            cid = channels.get(rec.channel_id)
            if cid is None:
                out.dropped += 1
                continue
            w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
            out.messages += 1
            out.first = rec.log_time if out.first is None else min(out.first, rec.log_time)
            out.last = rec.log_time if out.last is None else max(out.last, rec.log_time)
        elif isinstance(rec, mr.Metadata) and rec.name not in metadata:
            metadata.add(rec.name)  # each supervisor writes the same; the first is kept
            w.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, mr.Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        # the rest (a summary, if it survived) is rebuilt by the writer
    return w


def main(args) -> int:
    r = recover(args.file, args.output)
    span = (r.last - r.first) / 1e9 if r.messages else 0.0
    if r.segments > 1:
        how = (f"{r.segments} segments, " + ("all complete" if r.complete else
                                             f"{r.cut} cut off, the first: {r.error}"))
    else:
        how = "it was complete" if r.complete else f"its last record was cut off ({r.error})"
    print(f"swarm recover: kept {r.messages} messages on {r.channels} channels, {span:.2f} s of "
          f"recording, from {args.file} ({how}); wrote {args.output}"
          + (f"; dropped {r.dropped} messages whose channel was lost" if r.dropped else ""))
    return 0
