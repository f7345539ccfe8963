//! The SparkFun Edge (Apollo3) build: it compiles, links at the bootloader's load address,
//! fits the board, and makes no heap allocation anywhere.

mod firmware_support;

use std::path::Path;
use std::process::Command;

use firmware_support::{
    build_firmware, build_firmware_with, build_refused, default_model, flash_and_ram, require_tool,
    section_sizes,
};

/// Apollo3 flash after the 48 KB Ambiq secure bootloader, and its SRAM (memory/apollo3.x).
const FLASH_BYTES: u64 = 960 * 1024;
const RAM_BYTES: u64 = 384 * 1024;
/// The stack reserve build.rs keeps free.
const STACK_RESERVE: u64 = 8 * 1024;

#[test]
fn apollo3_firmware_builds_links_and_fits() {
    check(&build_firmware("apollo3", &default_model()));
}

/// The `compiled` firmware (the model compiled at build time) for the same board.
#[test]
fn apollo3_compiled_firmware_builds_links_and_fits() {
    check(&build_firmware_with(
        "apollo3",
        &["compiled"],
        &default_model(),
    ));
}

fn check(elf: &Path) {
    let elf = elf.to_path_buf();
    let (flash, ram) = flash_and_ram(&elf);
    println!("apollo3: flash {flash} B, static RAM {ram} B");
    assert!(flash <= FLASH_BYTES, "flash {flash} B > {FLASH_BYTES} B");
    assert!(
        ram + STACK_RESERVE <= RAM_BYTES,
        "RAM {ram} B + stack > {RAM_BYTES} B"
    );

    // Linked where the bootloader jumps (0xC000), data in SRAM (0x1000_0000).
    require_tool("arm-none-eabi-objdump");
    let headers = Command::new("arm-none-eabi-objdump")
        .arg("-h")
        .arg(&elf)
        .output()
        .expect("objdump");
    let headers = String::from_utf8_lossy(&headers.stdout);
    let vma = |section: &str| {
        headers
            .lines()
            .find_map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                (f.len() > 3 && f[1] == section).then(|| u64::from_str_radix(f[3], 16).unwrap())
            })
            .unwrap_or_else(|| panic!("no {section} in\n{headers}"))
    };
    assert_eq!(vma(".vector_table"), 0xC000);
    assert_eq!(vma(".bss") & 0xFFF0_0000, 0x1000_0000);

    // The binary image the Ambiq loader takes.
    let bin = elf.with_extension("bin");
    let status = Command::new("arm-none-eabi-objcopy")
        .args(["-O", "binary"])
        .arg(&elf)
        .arg(&bin)
        .status()
        .expect("objcopy");
    assert!(status.success());
    let bin_len = std::fs::metadata(&bin).unwrap().len();
    assert!(
        bin_len <= flash + 16 && bin_len >= flash - 16,
        "bin {bin_len} B vs flash {flash} B"
    );

    // No heap: the allocator refuses every request, and with LTO it is only linked if some
    // code path calls it. It is absent.
    let symbols = Command::new("arm-none-eabi-nm")
        .args(["-C"])
        .arg(&elf)
        .output()
        .expect("nm");
    let symbols = String::from_utf8_lossy(&symbols.stdout);
    for needle in ["NoHeap", "__rust_alloc", "__rg_alloc", "__rdl_alloc"] {
        assert!(
            !symbols.contains(needle),
            "the firmware links an allocation path ({needle})"
        );
    }
    assert!(section_sizes(&elf).iter().any(|(s, _)| s == ".text"));
}

#[test]
fn a_file_the_interpreter_refuses_fails_the_build() {
    // build.rs validates the model with tflite_rs::micro, as the firmware would at start-up.
    let model = firmware_support::root().join("fixtures/models/kinematics_authors.json");
    let stderr = build_refused("apollo3", &model);
    assert!(
        stderr.contains("not a model this firmware can run"),
        "the build failed for another reason:\n{stderr}"
    );
}
