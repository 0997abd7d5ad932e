// Convert the npm package `bunny` 1.0.1 (Stanford bunny, y-up, {positions, cells})
// into scenes/bunny.obj in rayvis's z-up world.
//
// Usage (run once; the output is committed):
//   cd /tmp && npm pack bunny@1.0.1 && tar xzf bunny-1.0.1.tgz
//   node scripts/convert_bunny.js /tmp/package/index.js scenes/bunny.obj
//
// Rotation y-up -> z-up, +90 degrees about x: (x, y, z) -> (x, -z, y). It is a
// proper rotation (determinant +1), so triangle winding and outward normals are kept;
// the bunny's feet (smallest y) end up at the smallest z.
"use strict";
const fs = require("fs");
const path = require("path");

const [source, target] = process.argv.slice(2);
if (!source || !target) {
  console.error("usage: node convert_bunny.js PACKAGE/index.js OUT.obj");
  process.exit(2);
}
const bunny = require(path.resolve(source));
if (bunny.positions.length !== 1839 || bunny.cells.length !== 3674) {
  console.error(`unexpected sizes: ${bunny.positions.length} vertices, ${bunny.cells.length} cells`);
  process.exit(1);
}
const lines = [
  "# Stanford bunny (Stanford 3D Scanning Repository), from the npm package bunny 1.0.1.",
  "# Converted by scripts/convert_bunny.js: y-up -> z-up, (x, y, z) -> (x, -z, y).",
  `# ${bunny.positions.length} vertices, ${bunny.cells.length} triangles.`,
  "o bunny",
];
for (const [x, y, z] of bunny.positions) {
  lines.push(`v ${x} ${-z === 0 ? 0 : -z} ${y}`);
}
for (const cell of bunny.cells) {
  if (cell.length !== 3) {
    console.error(`non-triangle cell ${cell}`);
    process.exit(1);
  }
  lines.push(`f ${cell.map((i) => i + 1).join(" ")}`);
}
fs.writeFileSync(target, lines.join("\n") + "\n");
console.error(`wrote ${target}`);
