//! SVG figures of a run record (the paper's figures 8-13).
