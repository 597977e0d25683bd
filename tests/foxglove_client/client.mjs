// A viewer stand-in on the protocol's own client library, @foxglove/ws-protocol, over `ws`.
//
//   node client.mjs URL TOPIC COUNT SUBPROTOCOL TIMEOUT_S
//
// Connects offering SUBPROTOCOL ("default" = the library's own FoxgloveClient.SUPPORTED_SUBPROTOCOL),
// subscribes to TOPIC once it is advertised, and prints one JSON object per line on stdout:
// {"event":"serverInfo"...}, {"event":"advertise","channels":[...]}, {"event":"message",
// "logTime":"<ns>","data":"<base64 payload>"} for the first COUNT messages, and a last
// {"event":"done",...} (or {"event":"failed","error":...} when the handshake is refused).
// TOPIC "*" subscribes to every channel; COUNT 0 prints no message and counts until TIMEOUT_S
// or SIGTERM (benchmarks/bench_foxglove.py), then prints {"event":"done","counts":{topic: n}}.
// URL "@FILE" waits for FILE (the bridge's foxglove.json) and connects to the "url" in it.
import { readFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [target, topic, countText, subprotocolArg, timeoutText] = process.argv.slice(2);
const readUrl = async (path) => {
  for (;;) {
    try {
      return JSON.parse(readFileSync(path, "utf8")).url;
    } catch {
      await new Promise((resolve) => setTimeout(resolve, 20));
    }
  }
};
const url = target.startsWith("@") ? await readUrl(target.slice(1)) : target;
const wanted = Number(countText);
const subprotocol =
  subprotocolArg === "default" ? FoxgloveClient.SUPPORTED_SUBPROTOCOL : subprotocolArg;
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");

const ws = new WebSocket(url, [subprotocol]);
ws.on("unexpected-response", (_req, res) => {
  let body = "";
  res.on("data", (chunk) => (body += chunk));
  res.on("end", () => {
    out({ event: "failed", status: res.statusCode, body, subprotocol });
    process.exit(0);
  });
});
const client = new FoxgloveClient({ ws });
let received = 0;
let channels = [];
const topicOf = new Map();
const counts = {};
const finish = (why) => {
  out({ event: "done", why, received, counts, protocol: ws.protocol, subprotocol });
  client.close();
  process.exit(0);
};
setTimeout(() => finish("timeout"), Number(timeoutText) * 1000);
process.on("SIGTERM", () => finish("stopped"));

client.on("serverInfo", (info) => out({ event: "serverInfo", ...info }));
client.on("status", (status) => out({ event: "status", ...status }));
client.on("advertise", (advertised) => {
  channels = channels.concat(advertised);
  out({ event: "advertise", channels: advertised });
  for (const channel of advertised.filter((c) => topic === "*" || c.topic === topic)) {
    topicOf.set(client.subscribe(channel.id), channel.topic);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const name = topicOf.get(subscriptionId);
  counts[name] = (counts[name] ?? 0) + 1;
  if (wanted === 0) {
    return;
  }
  if (received < wanted) {
    const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
    out({ event: "message", logTime: timestamp.toString(), data: bytes.toString("base64") });
  }
  received += 1;
  if (received >= wanted) {
    finish("count");
  }
});
client.on("error", (err) => out({ event: "error", error: String(err?.message ?? err) }));
client.on("close", () => finish("closed"));
