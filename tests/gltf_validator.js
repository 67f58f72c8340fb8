// Runs the Khronos glTF validator (npm package gltf-validator, found through NODE_PATH) on each
// file named on the command line and prints their reports as one JSON array on stdout.
const fs = require("fs");
const validator = require("gltf-validator");

async function main(paths) {
    const reports = [];
    for (const path of paths) {
        const bytes = new Uint8Array(fs.readFileSync(path));
        reports.push(await validator.validateBytes(bytes, {uri: path, maxIssues: 0}));
    }
    process.stdout.write(JSON.stringify(reports));
}

main(process.argv.slice(2)).catch((error) => {
    process.stderr.write(`${error}\n`);
    process.exit(1);
});
