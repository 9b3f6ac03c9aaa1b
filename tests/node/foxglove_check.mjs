// Reads an MCAP log with Foxglove's own libraries and checks its review topics.
//   node foxglove_check.mjs LOG.mcap
// @mcap/core reads the file (its indexed reader when the summary is there, else its stream
// reader), @mcap/support decompresses the chunks, and every /scene message is validated with ajv
// against the JSON Schema of foxglove.SceneUpdate published in @foxglove/schemas. Prints one JSON
// object: per topic its schema name and message count, the /scene validation errors (the first
// few), the arrows and cylinders of the first and last scene message, the attachments.
import { readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import foxgloveSchemas from "@foxglove/schemas/jsonschema.js";
const { SceneUpdate } = foxgloveSchemas;
import Ajv from "ajv";

const path = process.argv[2];
const bytes = new Uint8Array(await readFile(path));
const decompressHandlers = await loadDecompressHandlers();
const ajv = new Ajv({ allErrors: true, strict: false });
const validScene = ajv.compile(SceneUpdate);
const decoder = new TextDecoder();

const channels = new Map();
const schemas = new Map();
const topics = {};
const errors = [];
const scenes = [];
const attachments = [];
let indexed = false;

function message(channelId, data) {
  const channel = channels.get(channelId);
  const entry = (topics[channel.topic] ??= { schema: schemas.get(channel.schemaId), count: 0 });
  entry.count += 1;
  if (channel.topic !== "/scene") return;
  const value = JSON.parse(decoder.decode(data));
  if (!validScene(value) && errors.length < 5) errors.push(ajv.errorsText(validScene.errors));
  scenes.push(value);
}

try {
  const readable = {
    size: async () => BigInt(bytes.byteLength),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  indexed = true;
  for (const [id, s] of reader.schemasById) schemas.set(id, s.name);
  for (const [id, c] of reader.channelsById) channels.set(id, c);
  for await (const m of reader.readMessages()) message(m.channelId, m.data);
  for await (const a of reader.readAttachments()) attachments.push({ name: a.name, logTime: String(a.logTime), size: a.data.byteLength });
} catch (err) {
  // no summary (a run killed outright): Foxglove's stream reader reads the records in order
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  for (let r; (r = stream.nextRecord()); ) {
    if (r.type === "Schema") schemas.set(r.id, r.name);
    else if (r.type === "Channel") channels.set(r.id, r);
    else if (r.type === "Message") message(r.channelId, r.data);
    else if (r.type === "Attachment") attachments.push({ name: r.name, logTime: String(r.logTime), size: r.data.byteLength });
  }
}

function shape(scene) {
  if (!scene) return null;
  return scene.entities.map((e) => ({ id: e.id, frame_id: e.frame_id, frame_locked: e.frame_locked,
    arrows: e.arrows.length, cylinders: e.cylinders.length, texts: e.texts.map((t) => t.text) }));
}

console.log(JSON.stringify({ indexed, topics, scene_messages: scenes.length, scene_errors: errors,
  first: shape(scenes[0]), last: shape(scenes[scenes.length - 1]), attachments }));
