//! Turns the top-level `modelDescription.xml` (the one source of truth of PkmFlex's
//! interface) into the Rust variable table `$OUT_DIR/model_description.rs`, included by
//! `src/fmi/variables.rs`, and links the unwinder statically: see `fmi_build`.

fn main() {
    fmi_build::build_script();
}
