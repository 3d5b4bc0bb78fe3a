// Validate a .glb/.gltf with the Khronos glTF-Validator and print the report as JSON.
// Usage: node tests/crowd/validate_gltf.mjs FILE.glb   (needs `npm install gltf-validator`;
// set NODE_PATH to the folder holding node_modules if it is installed elsewhere).
// Exit code: 0 when the report has no errors, 1 when it has, 2 on bad usage.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate_gltf.mjs FILE.glb");
  process.exit(2);
}
const require = createRequire(path.join(process.cwd(), "noop.js"));
const validator = require("gltf-validator");
const bytes = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(bytes, {
  uri: path.basename(file),
  maxIssues: 200,
  externalResourceFunction: () => Promise.reject(new Error("no external resources")),
});
console.log(JSON.stringify(report, null, 2));
process.exit(report.issues.numErrors === 0 ? 0 : 1);
