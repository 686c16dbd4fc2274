// Validate a glTF / GLB file with the Khronos glTF validator; print its JSON report.
// usage: node gltf_validate.js <path to the gltf-validator package folder> <file>
const fs = require("fs");
const validator = require(process.argv[2]);
const asset = fs.readFileSync(process.argv[3]);
validator.validateBytes(new Uint8Array(asset), { maxIssues: 100 })
    .then((report) => { console.log(JSON.stringify(report)); })
    .catch((error) => { console.error("validation failed: " + error); process.exit(1); });
