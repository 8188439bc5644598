// An independent reader of swarm's MCAP files: @mcap/core, the reference TypeScript library.
//
//   node check.mjs FILE.mcap ...   -> one JSON line per file
//
// Each file is read twice: with the indexed reader (summary, chunk indexes, every chunk CRC
// checked) and with the streaming reader (every record in file order, CRCs checked). The
// /viz/scene messages are validated with ajv against the foxglove.SceneUpdate JSON schema of
// @foxglove/schemas (and the schema in the file is compared with it); every other json
// channel against the schema the file carries for it.
import { readFile } from "node:fs/promises";
import { isDeepStrictEqual } from "node:util";

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import foxglove from "@foxglove/schemas/jsonschema.js";
import AjvModule from "ajv";

const Ajv = AjvModule.default ?? AjvModule; // a CommonJS module seen from ESM
const decompressHandlers = await loadDecompressHandlers();
const ajv = new Ajv({ strict: true, allErrors: false });
const officialScene = foxglove.SceneUpdate;
const validateScene = ajv.compile(officialScene);
const decoder = new TextDecoder();

async function indexed(buf) {
  const readable = {
    size: async () => BigInt(buf.length),
    read: async (offset, length) => buf.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const topics = {};
  const channels = new Map();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    channels.set(id, { topic: ch.topic, encoding: ch.messageEncoding, schema });
  }
  const viz = { scene: 0, metrics: 0, invalid: 0, first_error: null };
  const validators = new Map();
  let sceneSchemaMatches = null;
  let messages = 0;
  let lastLogTime = -1n;
  let ordered = true;
  for await (const msg of reader.readMessages({ validateCrcs: true })) {
    messages += 1;
    if (msg.logTime < lastLogTime) ordered = false;
    lastLogTime = msg.logTime;
    const ch = channels.get(msg.channelId);
    topics[ch.topic] = (topics[ch.topic] ?? 0) + 1;
    if (ch.encoding !== "json") continue;
    let validate = validators.get(msg.channelId);
    if (validate === undefined) {
      const fileSchema = JSON.parse(decoder.decode(ch.schema.data));
      if (ch.schema.name === "foxglove.SceneUpdate") {
        sceneSchemaMatches = isDeepStrictEqual(fileSchema, officialScene);
        validate = validateScene;
      } else {
        validate = ajv.compile(fileSchema);
      }
      validators.set(msg.channelId, validate);
    }
    if (ch.topic === "/viz/scene") viz.scene += 1;
    if (ch.topic === "/viz/metrics") viz.metrics += 1;
    const value = JSON.parse(decoder.decode(msg.data));
    if (!validate(value)) {
      viz.invalid += 1;
      viz.first_error ??= `${ch.topic}: ${ajv.errorsText(validate.errors)}`;
    }
  }
  return {
    messages,
    summary_messages: Number(reader.statistics?.messageCount ?? -1n),
    chunks: reader.chunkIndexes.length,
    log_time_ordered: ordered,
    topics,
    viz,
    scene_schema_matches: sceneSchemaMatches,
  };
}

function streamed(buf) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(buf);
  let messages = 0;
  let footer = false;
  for (let rec; (rec = reader.nextRecord()); ) {
    if (rec.type === "Message") messages += 1;
    if (rec.type === "Footer") footer = true;
  }
  return { messages, footer, done: reader.done() };
}

for (const file of process.argv.slice(2)) {
  const out = { file };
  try {
    const buf = new Uint8Array(await readFile(file));
    out.stream = streamed(buf);
    Object.assign(out, await indexed(buf));
    out.ok = true;
  } catch (err) {
    out.ok = false;
    out.error = String(err?.message ?? err);
  }
  console.log(JSON.stringify(out));
}
