// The browser test's page (tests/browser.rs): in headless Chromium, it connects to the live
// view with Foxglove's published WebSocket client (npm @foxglove/ws-protocol, the
// FoxgloveClient as its README shows it: a browser WebSocket offering the client's
// SUPPORTED_SUBPROTOCOL), subscribes to the topics it is given once they are advertised,
// and validates every message's JSON payload against the JSON Schema advertised with its
// channel (ajv, JSON Schema draft-07, all errors). Bundled by esbuild (run.js), never
// committed as a bundle.
//
// Query of the page's URL:
//   ws     the server's URL (ws://HOST:PORT)
//   topics comma-separated topics to subscribe to
//   min    messages per topic after which the page is done
//
// The result is window.__result (read by run.js): done (every topic has `min` messages, or
// an error ended it), error, the negotiated subprotocol, serverInfo's name, per topic the
// channel as advertised (schema name and encodings, the schema's title and required
// fields), the messages received, valid and invalid, their log times' range, the first
// failures with ajv's errors, /tf's child frames, and the checker's self-check: on the
// first valid message of each topic, copies made wrong on purpose (a required field
// removed; a required field of the wrong type) must be rejected by the same validator, so
// that "no failures" cannot come from a checker that accepts anything.
import { FoxgloveClient } from "@foxglove/ws-protocol";
import Ajv from "ajv";

const FAILURES_KEPT = 10;
/// Log times before 2020-01-01 are not on the wall clock's epoch.
const EPOCH_2020_NS = 1577836800n * 1000000000n;

const query = new URLSearchParams(window.location.search);
const url = query.get("ws");
const topics = (query.get("topics") || "").split(",").filter((t) => t !== "");
const min = Number(query.get("min") || "1");

const result = {
  done: false,
  error: null,
  url,
  topics,
  min,
  library: "@foxglove/ws-protocol FoxgloveClient",
  offered: [FoxgloveClient.SUPPORTED_SUBPROTOCOL],
  subprotocol: null,
  serverName: null,
  channels: {},
  received: {},
  valid: {},
  invalid: {},
  logTimeNs: {},
  failures: [],
  selfCheck: {},
  tfChildFrames: [],
};
window.__result = result;

function finish(error) {
  if (result.done) return;
  result.error = error;
  result.done = true;
  try {
    client.close();
  } catch (e) {
    // already closed
  }
}

const ajv = new Ajv({ allErrors: true, strict: false });
/// subscription id -> { topic, validate }
const subscriptions = new Map();
const tfFrames = new Set();

/// The checker's self-check on a valid message `msg` of `topic`: a copy without its first
/// required field and a copy with it replaced by a value of another JSON type must both
/// fail `validate`; returns what happened.
function selfCheck(validate, schema, msg) {
  const required = Array.isArray(schema.required) ? schema.required : [];
  if (required.length === 0) {
    return { field: null, missingRejected: false, wrongTypeRejected: false, why: "the schema requires no field" };
  }
  const field = required[0];
  const missing = structuredClone(msg);
  delete missing[field];
  const wrong = structuredClone(msg);
  // a value of a JSON type the field does not have (an object if it is not one, else a string)
  wrong[field] = typeof msg[field] === "object" && msg[field] !== null && !Array.isArray(msg[field]) ? "wrong" : { wrong: true };
  const missingRejected = !validate(missing);
  const wrongTypeRejected = !validate(wrong);
  const originalValid = validate(msg);
  return { field, missingRejected, wrongTypeRejected, originalValid };
}

function onMessage(ev) {
  const sub = subscriptions.get(ev.subscriptionId);
  if (sub === undefined) {
    result.failures.push({ topic: null, error: `message on unknown subscription ${ev.subscriptionId}` });
    return;
  }
  const { topic, validate, schema } = sub;
  const index = result.received[topic];
  result.received[topic] = index + 1;
  const range = result.logTimeNs[topic];
  const t = ev.timestamp;
  if (range.first === null) range.first = t.toString();
  range.last = t.toString();
  if (t < EPOCH_2020_NS) range.beforeEpoch2020 += 1;
  let msg;
  try {
    msg = JSON.parse(new TextDecoder().decode(ev.data));
  } catch (e) {
    result.invalid[topic] += 1;
    if (result.failures.length < FAILURES_KEPT) result.failures.push({ topic, index, error: `not JSON: ${e}` });
    return;
  }
  if (validate(msg)) {
    result.valid[topic] += 1;
    if (!(topic in result.selfCheck)) result.selfCheck[topic] = selfCheck(validate, schema, msg);
  } else {
    result.invalid[topic] += 1;
    if (result.failures.length < FAILURES_KEPT) {
      result.failures.push({ topic, index, error: ajv.errorsText(validate.errors), message: msg });
    }
  }
  if (topic === "/tf" && typeof msg.child_frame_id === "string" && !tfFrames.has(msg.child_frame_id)) {
    tfFrames.add(msg.child_frame_id);
    result.tfChildFrames = [...tfFrames].sort();
  }
  if (topics.every((tp) => result.received[tp] >= min)) finish(null);
}

function onAdvertise(channels) {
  for (const ch of channels) {
    if (!topics.includes(ch.topic) || ch.topic in result.channels) continue;
    const entry = {
      id: ch.id,
      encoding: ch.encoding,
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding ?? null,
      title: null,
      required: null,
    };
    result.channels[ch.topic] = entry;
    let schema;
    try {
      schema = JSON.parse(ch.schema);
    } catch (e) {
      finish(`${ch.topic}: the advertised schema is not JSON: ${e}`);
      return;
    }
    entry.title = schema.title ?? null;
    entry.required = Array.isArray(schema.required) ? schema.required : null;
    if (ch.encoding !== "json" || ch.schemaEncoding !== "jsonschema") {
      finish(`${ch.topic}: encoding ${ch.encoding} / schema encoding ${ch.schemaEncoding}, expected json / jsonschema`);
      return;
    }
    let validate;
    try {
      validate = ajv.compile(schema);
    } catch (e) {
      finish(`${ch.topic}: ajv cannot compile the advertised schema: ${e}`);
      return;
    }
    result.received[ch.topic] = 0;
    result.valid[ch.topic] = 0;
    result.invalid[ch.topic] = 0;
    result.logTimeNs[ch.topic] = { first: null, last: null, beforeEpoch2020: 0 };
    const id = client.subscribe(ch.id);
    subscriptions.set(id, { topic: ch.topic, validate, schema });
  }
}

let client;
try {
  if (!url || topics.length === 0) throw new Error("the page needs ?ws=URL&topics=A,B");
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  ws.addEventListener("open", () => {
    result.subprotocol = ws.protocol;
  });
  client = new FoxgloveClient({ ws });
  client.on("serverInfo", (info) => {
    result.serverName = info.name;
  });
  client.on("advertise", onAdvertise);
  client.on("message", onMessage);
  client.on("error", (e) => finish(`client error: ${e && e.message ? e.message : e}`));
  client.on("close", (ev) => finish(`connection closed (code ${ev.code}) before ${min} messages on each of ${topics}`));
} catch (e) {
  finish(`${e}`);
}
