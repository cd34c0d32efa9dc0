// Validates .glb files with the Khronos glTF validator; prints one JSON line per file:
// {"file", "errors", "warnings", "messages": [first errors]}. Exit status 0 whatever it finds
// (the caller judges), 2 when a file cannot be read.
import { readFile } from "node:fs/promises";
import { validateBytes } from "gltf-validator";

for (const file of process.argv.slice(2)) {
  let bytes;
  try {
    bytes = new Uint8Array(await readFile(file));
  } catch (error) {
    console.error(`${file}: ${error.message}`);
    process.exit(2);
  }
  const report = await validateBytes(bytes, { maxIssues: 50 });
  const messages = report.issues.messages
    .filter((m) => m.severity === 0)
    .slice(0, 5)
    .map((m) => `${m.code} ${m.pointer ?? ""}: ${m.message}`);
  console.log(
    JSON.stringify({
      file,
      errors: report.issues.numErrors,
      warnings: report.issues.numWarnings,
      messages,
    }),
  );
}
