$schema: "https://json-schema.org/draft/2020-12/schema"
title: egbm specimen sheet row (config/specimens.tsv)
description: One row per specimen. Image rows take a window of a photograph; voronoi rows name a Table A2 composition.
type: object
required: [id, kind]
properties:
  id: {type: string, pattern: "^[A-Za-z0-9_.-]+$", description: specimen id used in every output path}
  kind: {enum: [image, voronoi]}
  photo: {type: [string, "null"], description: "image rows: a key of config photos"}
  centre_x_mm: {type: [number, "null"], description: "image rows: x of the centre of the flat edge, from the photo's left edge (mm)"}
  centre_y_mm: {type: [number, "null"], description: "image rows: y of that point, from the photo's top edge (mm)"}
  rotation_deg: {type: [number, "null"], description: "image rows: window rotation, counter-clockwise as seen in the photo (deg)"}
  voronoi: {type: [string, "null"], description: "voronoi rows: a key of config voronoi.compositions"}
  seed: {type: [integer, "null"], minimum: 0, description: "optional per-specimen seed offset: the specimen's DFN and Voronoi seeds are seeds.dfn + seed and seeds.voronoi + seed; empty: the stage seed plus a stable hash of the id (never the row position, so adding rows changes no other specimen)"}
allOf:
  - if: {properties: {kind: {const: image}}}
    then: {required: [photo, centre_x_mm, centre_y_mm, rotation_deg], properties: {photo: {type: string}, centre_x_mm: {type: number}, centre_y_mm: {type: number}, rotation_deg: {type: number}}}
  - if: {properties: {kind: {const: voronoi}}}
    then: {required: [voronoi], properties: {voronoi: {type: string}}}
