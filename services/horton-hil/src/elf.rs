//! The address of a data symbol in an AVR ELF file (ELF32, little-endian):
//! enough of the format to read `.symtab`, so that the harness can read the
//! firmware's counters out of the simulated SRAM.

/// AVR data addresses are linked at this offset in the ELF.
const AVR_DATA_OFFSET: u32 = 0x0080_0000;

fn u16_at(b: &[u8], o: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(o..o + 2)?.try_into().ok()?))
}
fn u32_at(b: &[u8], o: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(o..o + 4)?.try_into().ok()?))
}

/// The SRAM address and size of `name`, if the file has it.
pub fn data_symbol(elf: &[u8], name: &str) -> Option<(u32, u32)> {
    if elf.get(..6)? != b"\x7fELF\x01\x01" {
        return None;
    }
    let shoff = u32_at(elf, 0x20)? as usize;
    let shentsize = u16_at(elf, 0x2E)? as usize;
    let shnum = u16_at(elf, 0x30)? as usize;
    let section = |k: usize| shoff + k * shentsize;
    for k in 0..shnum {
        let s = section(k);
        if u32_at(elf, s + 4)? != 2 {
            continue; // SHT_SYMTAB
        }
        let off = u32_at(elf, s + 0x10)? as usize;
        let size = u32_at(elf, s + 0x14)? as usize;
        let strtab = section(u32_at(elf, s + 0x18)? as usize);
        let str_off = u32_at(elf, strtab + 0x10)? as usize;
        for sym in (off..off + size).step_by(16) {
            let name_off = str_off + u32_at(elf, sym)? as usize;
            let end = elf.get(name_off..)?.iter().position(|&c| c == 0)?;
            if &elf[name_off..name_off + end] == name.as_bytes() {
                let value = u32_at(elf, sym + 4)?;
                return Some((value.checked_sub(AVR_DATA_OFFSET)?, u32_at(elf, sym + 8)?));
            }
        }
    }
    None
}
