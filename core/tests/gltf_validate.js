// Validates a glTF file with the Khronos glTF validator and prints its report's issues.
// Usage: node gltf_validate.js VALIDATOR_PACKAGE FILE.gltf
// VALIDATOR_PACKAGE is the installed npm package `gltf-validator` (see .ci/gltf-validator.sh).
// Exits 1 when the report has errors, 2 when the file or the validator cannot be read.
'use strict';
const fs = require('fs');
const path = require('path');

const [packageDir, file] = process.argv.slice(2);
if (!packageDir || !file) {
  console.error('usage: node gltf_validate.js VALIDATOR_PACKAGE FILE.gltf');
  process.exit(2);
}
const validator = require(path.resolve(packageDir));
const dir = path.dirname(file);
validator
  .validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: path.basename(file),
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(dir, decodeURIComponent(uri)), (error, data) =>
          error ? reject(error.toString()) : resolve(new Uint8Array(data)));
      }),
  })
  .then((report) => {
    const issues = report.issues;
    console.log(JSON.stringify({
      validator: report.validatorVersion,
      numErrors: issues.numErrors,
      numWarnings: issues.numWarnings,
      numInfos: issues.numInfos,
      numHints: issues.numHints,
      messages: issues.messages,
    }, null, 1));
    process.exit(issues.numErrors > 0 ? 1 : 0);
  })
  .catch((error) => {
    console.error(`gltf_validate: ${error}`);
    process.exit(2);
  });
