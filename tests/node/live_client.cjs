// A viewer of `beamtwin ... --live` built on Foxglove's own client library
// (@foxglove/ws-protocol's FoxgloveClient over the `ws` WebSocket, offering `foxglove.sdk.v1`:
// the only subprotocol the Foxglove SDK's server accepts), with no code from this repository.
// It subscribes to every channel the server advertises, checks each JSON message against the
// channel's advertised JSON schema (Ajv, draft 2020-12), decodes the protobuf scene with the
// advertised descriptor (protobufjs) and compares its fields with Foxglove's own
// `foxglove.SceneUpdate` schema (@foxglove/schemas), keeps what the server pushes or answers about
// parameters, and prints a JSON summary once the server closes the connection.
//
// usage: node live_client.cjs '{"port": N, ...}' (made by tests/node/install.sh; NODE_PATH names
// its node_modules). Options:
//   port, timeout_s (60)        the server (127.0.0.1) and how long to watch at most
//   subprotocol                 offer this instead of foxglove.sdk.v1 ("default": the library's own)
//   stagger_ms (0)              subscribe to /daq/sample first and to the other channels this late
//   keep ([])                   topics whose messages are kept whole in the summary
//   ready_file                  written once every advertised channel is subscribed
//   ops ([])                    {at_s, op, ...} carried out once a /daq/sample at or after at_s
//                               arrives: op "set" {name, value}, "get" {names},
//                               "subscribe_params" {names}
"use strict";

const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const Ajv2020 = require("ajv/dist/2020").default;
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const foxgloveSchemas = require("@foxglove/schemas/jsonschema");

const opts = JSON.parse(process.argv[2] || "{}");
const port = opts.port;
const timeoutMs = (opts.timeout_s ?? 60) * 1000;
const keep = new Set(opts.keep ?? []);
const ops = [...(opts.ops ?? [])].sort((a, b) => a.at_s - b.at_s);
const subprotocol =
  opts.subprotocol === "default"
    ? FoxgloveClient.SUPPORTED_SUBPROTOCOL
    : opts.subprotocol ?? "foxglove.sdk.v1";

// schemars writes number formats (double, uint32, ...): known to Ajv, not checked as formats.
const ajv = new Ajv2020({ strict: true, allErrors: false });
for (const f of ["double", "float", "int8", "int16", "int32", "int64", "uint", "uint8", "uint16", "uint32", "uint64"]) {
  ajv.addFormat(f, true);
}

const out = {
  subprotocol_offered: subprotocol,
  protocol: null,
  server_info: null,
  channels: {},
  topics: {},
  kept: {},
  scene: { count: 0, cubes_min: null, cubes_max: null, fields_not_in_foxglove_schema: [] },
  parameter_values: [],
  pushed: [],
  sent: [],
  close: null,
  errors: [],
};

const ws = new WebSocket(`ws://127.0.0.1:${port}`, [subprotocol]);
const client = new FoxgloveClient({ ws });
const byId = new Map(); // channel id -> {topic, validate | proto}
const subs = new Map(); // subscription id -> channel id
let subscribedAll = false;

function topicStats(topic) {
  if (!out.topics[topic]) {
    out.topics[topic] = { count: 0, first_t_s: null, last_t_s: null, in_order: true, invalid: 0, first_error: null, t_s: [] };
  }
  return out.topics[topic];
}

function prepare(ch) {
  const info = { topic: ch.topic };
  try {
    if (ch.encoding === "json" && ch.schemaEncoding === "jsonschema") {
      info.validate = ajv.compile(JSON.parse(ch.schema));
    } else if (ch.encoding === "protobuf") {
      const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
      info.proto = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
    } else {
      out.errors.push(`${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding} not checked`);
    }
  } catch (e) {
    out.errors.push(`${ch.topic}: its schema does not compile: ${e.message}`);
  }
  return info;
}

// Every field of a decoded protobuf message must be a property of Foxglove's JSON schema of the
// same message (protobuf's Timestamp/Duration are {seconds, nanos}, JSON's {sec, nsec}).
function fieldsNotIn(value, schema, path, found) {
  if (value === null || typeof value !== "object" || !schema) return;
  if (Array.isArray(value)) {
    for (const v of value) fieldsNotIn(v, schema.items, `${path}[]`, found);
    return;
  }
  const props = schema.properties ?? {};
  const isTime = props.sec !== undefined && props.nsec !== undefined;
  for (const [k, v] of Object.entries(value)) {
    if (isTime && (k === "seconds" || k === "nanos")) continue;
    if (!(k in props)) {
      found.add(`${path}.${k}`);
      continue;
    }
    fieldsNotIn(v, props[k], `${path}.${k}`, found);
  }
}

function subscribeAll(channels) {
  for (const ch of channels) {
    if (byId.has(ch.id)) continue;
    byId.set(ch.id, prepare(ch));
    out.channels[ch.topic] = { id: ch.id, encoding: ch.encoding, schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding };
  }
  const first = [...byId.entries()].filter(([, c]) => c.topic === "/daq/sample");
  const rest = [...byId.entries()].filter(([, c]) => c.topic !== "/daq/sample");
  const sub = (list) => {
    for (const [id] of list) {
      if (![...subs.values()].includes(id)) subs.set(client.subscribe(id), id);
    }
  };
  const done = () => {
    if (!subscribedAll && subs.size === byId.size) {
      subscribedAll = true;
      if (opts.ready_file) fs.writeFileSync(opts.ready_file, "subscribed\n");
    }
  };
  if (opts.stagger_ms > 0) {
    sub(first);
    setTimeout(() => {
      sub(rest);
      done();
    }, opts.stagger_ms);
  } else {
    sub([...first, ...rest]);
    done();
  }
}

function runOps(t) {
  while (ops.length > 0 && t >= ops[0].at_s) {
    const o = ops.shift();
    if (o.op === "set") {
      client.setParameters([{ name: o.name, value: o.value }], `set-${o.name}`);
    } else if (o.op === "get") {
      client.getParameters(o.names, "get");
    } else if (o.op === "subscribe_params") {
      client.subscribeParameterUpdates(o.names);
    } else {
      out.errors.push(`unknown op ${o.op}`);
    }
    out.sent.push({ t_s: t, ...o });
  }
}

const decoder = new TextDecoder();

client.on("open", () => {
  out.protocol = ws.protocol;
});
client.on("serverInfo", (info) => {
  out.server_info = { name: info.name, capabilities: info.capabilities };
});
client.on("advertise", subscribeAll);
client.on("parameterValues", (m) => {
  (m.id !== undefined ? out.parameter_values : out.pushed).push({ id: m.id ?? null, parameters: m.parameters });
});
client.on("status", (s) => out.errors.push(`status ${s.level}: ${s.message}`));
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = byId.get(subs.get(subscriptionId));
  if (!ch) {
    out.errors.push(`a message for unknown subscription ${subscriptionId}`);
    return;
  }
  const st = topicStats(ch.topic);
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  st.count += 1;
  if (ch.validate) {
    let m;
    try {
      m = JSON.parse(decoder.decode(bytes));
    } catch (e) {
      st.invalid += 1;
      st.first_error ??= `not JSON: ${e.message}`;
      return;
    }
    if (!ch.validate(m)) {
      st.invalid += 1;
      st.first_error ??= ajv.errorsText(ch.validate.errors);
    }
    const t = m.t_s;
    // The message's log time is its t_s.
    if (typeof t !== "number" || BigInt(Math.round(t * 1e9)) !== timestamp) {
      st.invalid += 1;
      st.first_error ??= `log time ${timestamp} ns for t_s ${t}`;
    }
    if (st.last_t_s !== null && !(t >= st.last_t_s)) st.in_order = false;
    st.first_t_s ??= t;
    st.last_t_s = t;
    st.t_s.push(t);
    if (keep.has(ch.topic)) (out.kept[ch.topic] ??= []).push(m);
    if (ch.topic === "/daq/sample") runOps(t);
  } else if (ch.proto) {
    try {
      const m = ch.proto.toObject(ch.proto.decode(bytes), { longs: Number, defaults: false });
      const found = new Set(out.scene.fields_not_in_foxglove_schema);
      const name = ch.proto.fullName.replace(/^\./, "").split(".").pop();
      if (!foxgloveSchemas[name]) throw new Error(`@foxglove/schemas has no ${name}`);
      fieldsNotIn(m, foxgloveSchemas[name], "", found);
      out.scene.fields_not_in_foxglove_schema = [...found];
      const cubes = (m.entities ?? []).reduce((n, e) => n + (e.cubes ?? []).length, 0);
      out.scene.count += 1;
      out.scene.cubes_min = Math.min(out.scene.cubes_min ?? cubes, cubes);
      out.scene.cubes_max = Math.max(out.scene.cubes_max ?? cubes, cubes);
      const t = Number(timestamp) / 1e9;
      if (st.last_t_s !== null && !(t >= st.last_t_s)) st.in_order = false;
      st.first_t_s ??= t;
      st.last_t_s = t;
      st.t_s.push(t);
    } catch (e) {
      st.invalid += 1;
      st.first_error ??= `protobuf: ${e.message}`;
    }
  }
});

let finished = false;
function finish() {
  if (finished) return;
  finished = true;
  process.stdout.write(JSON.stringify(out) + "\n", () => process.exit(0));
}
client.on("error", (e) => out.errors.push(`error: ${e.message}`));
client.on("close", (e) => {
  out.close = { code: e.code, reason: String(e.reason ?? ""), was_clean: e.wasClean };
  finish();
});
setTimeout(() => {
  out.errors.push(`timeout: still open after ${timeoutMs / 1000} s`);
  try {
    client.close();
  } catch {}
  setTimeout(finish, 500);
}, timeoutMs);
