// A matrix's rows as the heatmap shows them: grouped by cell, as of a time.
//
// A matrix's rows are observations (i, j, t, value). The heatmap at time T shows, for each
// cell, its latest observation at or before T: the map "as of" T, which is what the slider
// moves. A cell never observed by T is not drawn (not seen is not zero). The colour scale
// spans all rows of the matrix, so moving the slider never changes what a colour means.

import { linearScale } from "./colors.js";

/**
 * The heatmap's state: its rows grouped by cell, the distinct times, the colour scale, and
 * the features to draw as of a time.
 */
export class MatrixFrames {
  constructor(features) {
    this.byCell = new Map();
    const times = new Set();
    for (const f of features) {
      const p = f.properties;
      const key = `${p.i},${p.j}`;
      if (!this.byCell.has(key)) this.byCell.set(key, []);
      this.byCell.get(key).push(f);
      times.add(p.t);
    }
    for (const list of this.byCell.values()) list.sort((a, b) => a.properties.t - b.properties.t);
    this.times = [...times].sort((a, b) => a - b);
    this.scale = linearScale(features.map((f) => f.properties.value));
  }

  /** Each cell's latest feature with t <= t_s. */
  asOf(t_s) {
    const out = [];
    for (const list of this.byCell.values()) {
      let pick = null;
      for (const f of list) {
        if (f.properties.t <= t_s) pick = f;
        else break;
      }
      if (pick !== null) out.push(pick);
    }
    return out;
  }
}
