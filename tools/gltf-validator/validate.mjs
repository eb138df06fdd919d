// Validate a glTF 2.0 file with the official Khronos validator (npm gltf-validator) and print
// its JSON report on stdout. Usage: node validate.mjs FILE.glb|FILE.gltf
// Exit 0 when the validator ran (the report's issues.numErrors tells the verdict), 2 on bad usage
// or an unreadable file, 3 when the validator package is missing (npm install --prefix tools/gltf-validator).
import { readFile } from "node:fs/promises";
import path from "node:path";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb");
  process.exit(2);
}
let validator;
try {
  validator = await import("gltf-validator");
} catch (e) {
  console.error("gltf-validator is not installed: npm install --prefix tools/gltf-validator");
  process.exit(3);
}
const v = validator.default ?? validator;
let data;
try {
  data = await readFile(file);
} catch (e) {
  console.error(`${file}: ${e.message}`);
  process.exit(2);
}
const dir = path.dirname(file);
const report = await v.validateBytes(new Uint8Array(data), {
  uri: path.basename(file),
  maxIssues: 1000,
  externalResourceFunction: (uri) =>
    readFile(path.join(dir, decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
});
process.stdout.write(JSON.stringify(report, null, 2) + "\n");
