// Validates a .glb with the Khronos glTF validator (npm's gltf-validator): prints its
// report and exits 1 when it finds errors. Usage: node gltf_validate.js FILE.glb
const validator = require('gltf-validator');
const fs = require('fs');
const bytes = new Uint8Array(fs.readFileSync(process.argv[2]));
validator
    .validateBytes(bytes, { maxIssues: 100 })
    .then((report) => {
        console.log(JSON.stringify(report.issues, null, 1));
        process.exit(report.issues.numErrors > 0 ? 1 : 0);
    })
    .catch((e) => {
        console.error(e);
        process.exit(2);
    });
