//! Build script: with the cargo feature `embree` (on by default), binds Embree 3
//! with bindgen over `wrapper.h`, compiles the C shim for Embree's header-only
//! helpers with `cc`, and links `libembree3`. Without the feature it does nothing:
//! no Embree headers, no libclang, no C compiler, and the binary links no Embree.
//!
//! Embree comes from Debian's `libembree-dev` (3.13.5); bindgen needs libclang
//! (`libclang-dev`). Both are installed by `scripts/ensure-packages`.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "embree")]
    embree::bind_and_link();
}

#[cfg(feature = "embree")]
mod embree {
    use std::env;
    use std::path::PathBuf;

    /// Bind Embree's C API, build the shim and link `libembree3`.
    pub fn bind_and_link() {
        println!("cargo:rerun-if-changed=wrapper.h");
        println!("cargo:rerun-if-changed=csrc/embree_shim.h");
        println!("cargo:rerun-if-changed=csrc/embree_shim.c");

        if !std::path::Path::new("/usr/include/embree3/rtcore.h").exists()
            && env::var_os("EMBREE_INCLUDE_DIR").is_none()
        {
            println!(
            "cargo:warning=Embree 3 headers not found: install them with `apt-get install -y libembree-dev libclang-dev` (or run scripts/setup)"
        );
        }
        let include_dir = env::var("EMBREE_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into());
        if let Ok(lib_dir) = env::var("EMBREE_LIB_DIR") {
            println!("cargo:rustc-link-search=native={lib_dir}");
        }

        cc::Build::new()
            .file("csrc/embree_shim.c")
            .include(&include_dir)
            .include(".")
            .opt_level(2)
            .warnings(true)
            .compile("rayvis_embree_shim");

        println!("cargo:rustc-link-lib=dylib=embree3");

        let bindings = bindgen::Builder::default()
            .header("wrapper.h")
            .clang_arg(format!("-I{include_dir}"))
            .clang_arg("-I.")
            .allowlist_function("rtc.*")
            .allowlist_function("rayvis_.*")
            .allowlist_type("RTC.*")
            .allowlist_var("RTC.*")
            // A newtype, not a Rust enum: Embree may pass any integer as an error code.
            .newtype_enum("RTCError")
            .rustified_enum("RTCDeviceProperty")
            .constified_enum_module("RTCSceneFlags")
            .constified_enum_module("RTCBuildQuality")
            .constified_enum_module("RTCGeometryType")
            .constified_enum_module("RTCBufferType")
            .constified_enum_module("RTCFormat")
            .constified_enum_module("RTCIntersectContextFlags")
            .layout_tests(false)
            .derive_default(true)
            .derive_debug(true)
            .generate_comments(false)
            .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()))
            .generate()
            .expect("bindgen failed to generate Embree bindings (is libclang-dev installed?)");

        let out_path = PathBuf::from(env::var("OUT_DIR").unwrap()).join("embree_bindings.rs");
        bindings
            .write_to_file(out_path)
            .expect("could not write Embree bindings");
    }
}
