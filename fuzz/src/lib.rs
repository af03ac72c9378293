//! Shared code of the fuzz targets.

pub mod pipeline_case;
