// Compile Foxglove user scripts of the layout with TypeScript (strict) and run them on events.
//
//   node run_script.mjs < [{"source": "<ts>", "events": [{"topic": ..., "message": ...}]}, ...]
//
// Prints one JSON list, per script {"diagnostics": [compiler errors], "inputs": [...],
// "output": "...", "results": [what it returned for each event, null for undefined]}.
import ts from "typescript";

const chunks = [];
for await (const chunk of process.stdin) {
  chunks.push(chunk);
}
const jobs = JSON.parse(Buffer.concat(chunks).toString("utf8"));
const options = { strict: true, noEmit: true, target: ts.ScriptTarget.ES2020,
                  module: ts.ModuleKind.ES2020, lib: ["lib.es2020.d.ts"] };

// One program for all scripts: the standard library is read and checked once.
const names = jobs.map((_, i) => `script${i}.ts`);
const host = ts.createCompilerHost(options);
const readFile = host.readFile.bind(host);
host.readFile = (name) => (names.includes(name) ? jobs[names.indexOf(name)].source : readFile(name));
const fileExists = host.fileExists.bind(host);
host.fileExists = (name) => names.includes(name) || fileExists(name);
const program = ts.createProgram(names, options, host);

const out = [];
for (const [i, { source, events }] of jobs.entries()) {
  const diagnostics = ts.getPreEmitDiagnostics(program, program.getSourceFile(names[i])).map(
    (d) => ts.flattenDiagnosticMessageText(d.messageText, "\n"));
  const js = ts.transpileModule(source, {
    compilerOptions: { module: ts.ModuleKind.ES2020, target: ts.ScriptTarget.ES2020 },
  }).outputText;
  const mod = await import("data:text/javascript;base64," + Buffer.from(js).toString("base64"));
  const results = events.map((event) => mod.default(event) ?? null);
  out.push({ diagnostics, inputs: mod.inputs, output: mod.output, results });
}
process.stdout.write(JSON.stringify(out) + "\n");
