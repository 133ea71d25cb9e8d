// Validates Kubernetes manifests against the API's OpenAPI schemas (the kubernetes-models npm
// package, installed by deploy/install-deps.sh): node validate_k8s.js TOOLS_DIR FILE.yaml...
const fs = require("fs");
const path = require("path");
const modules = path.join(process.argv[2], "node_modules");
const yaml = require(path.join(modules, "js-yaml"));
const models = path.join(modules, "kubernetes-models");
let failed = 0, checked = 0;
for (const file of process.argv.slice(3)) {
  for (const doc of yaml.loadAll(fs.readFileSync(file, "utf8"))) {
    if (!doc) continue;
    const [group, version] = doc.apiVersion.includes("/") ? doc.apiVersion.split("/") : ["", doc.apiVersion];
    const dir = group ? path.join(models, group, version) : path.join(models, version);
    const Model = require(path.join(dir, doc.kind))[doc.kind];
    try {
      new Model(doc).validate();
      checked++;
    } catch (e) {
      failed++;
      console.error(`${file}: ${doc.kind} ${doc.metadata.name}: ${e.message}`);
    }
  }
}
console.log(`${checked} manifests valid, ${failed} invalid`);
process.exit(failed ? 1 : 0);
