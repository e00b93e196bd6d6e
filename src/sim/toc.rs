//! Tables of contents (TOC v2) shared by the log and param servers: item encoding, the
//! `TOC_INFO` / `TOC_GET_ITEM` requests on channel 0, and a CRC that identifies the layout
//! (clients cache a TOC by it, so it must be stable for a given table and change with it).
//!
//! Wire units only; the firmware's limit `strlen(group) + strlen(name) + 2 <= 26` holds for
//! every name we serve (checked in tests), which keeps every item reply within 30 bytes.

/// One TOC entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TocItem {
    pub group: &'static str,
    pub name: &'static str,
    /// Type byte as sent in the item reply (log: 1..=8; param: type | flags).
    pub type_byte: u8,
}

/// Firmware limit on `group.len() + name.len() + 2`.
#[cfg(test)]
pub const MAX_NAME_BYTES: usize = 26;

const TOC_GET_ITEM: u8 = 2;
const TOC_INFO: u8 = 3;

/// CRC-32 (IEEE 802.3, reflected, as zlib's `crc32`) of `bytes`, continuing from `crc`.
pub fn crc32_update(mut crc: u32, bytes: &[u8]) -> u32 {
    crc = !crc;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}

/// The layout CRC: chained over each item's type byte, group and name, in TOC order.
pub fn layout_crc(items: &[TocItem]) -> u32 {
    items.iter().fold(0, |crc, it| {
        let crc = crc32_update(crc, &[it.type_byte]);
        let crc = crc32_update(crc, it.group.as_bytes());
        crc32_update(crc, it.name.as_bytes())
    })
}

/// Answer a channel-0 TOC request (`data` = payload). `info_tail` is appended to the
/// `TOC_INFO` reply (the log TOC adds its block and variable limits). Unknown TOC commands
/// (the removed v1 ones) get no answer; an item id past the end gets the firmware's bare
/// `[0x02]`.
pub fn answer(data: &[u8], items: &[TocItem], crc: u32, info_tail: &[u8]) -> Option<Vec<u8>> {
    match data {
        [TOC_INFO, ..] => {
            let count = items.len() as u16;
            let mut out = vec![TOC_INFO];
            out.extend_from_slice(&count.to_le_bytes());
            out.extend_from_slice(&crc.to_le_bytes());
            out.extend_from_slice(info_tail);
            Some(out)
        }
        [TOC_GET_ITEM, lo, hi, ..] => {
            let id = u16::from_le_bytes([*lo, *hi]);
            Some(match items.get(id as usize) {
                Some(item) => item_reply(id, item),
                None => vec![TOC_GET_ITEM],
            })
        }
        _ => None,
    }
}

/// `[0x02, id u16, type, group \0 name \0]`.
pub fn item_reply(id: u16, item: &TocItem) -> Vec<u8> {
    let mut out = Vec::with_capacity(6 + item.group.len() + item.name.len());
    out.push(TOC_GET_ITEM);
    out.extend_from_slice(&id.to_le_bytes());
    out.push(item.type_byte);
    out.extend_from_slice(item.group.as_bytes());
    out.push(0);
    out.extend_from_slice(item.name.as_bytes());
    out.push(0);
    out
}

/// Check the firmware's name limit for every item (used by the table tests).
#[cfg(test)]
pub fn names_within_limit(items: &[TocItem]) -> Result<(), String> {
    for it in items {
        let n = it.group.len() + it.name.len() + 2;
        if n > MAX_NAME_BYTES {
            return Err(format!("{}.{}: {n} > {MAX_NAME_BYTES}", it.group, it.name));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ITEMS: [TocItem; 2] = [
        TocItem {
            group: "pm",
            name: "vbat",
            type_byte: 7,
        },
        TocItem {
            group: "range",
            name: "zrange",
            type_byte: 2,
        },
    ];

    #[test]
    fn crc32_matches_the_standard_check_value() {
        assert_eq!(crc32_update(0, b"123456789"), 0xCBF4_3926);
        assert_ne!(layout_crc(&ITEMS), layout_crc(&ITEMS[..1]));
    }

    #[test]
    fn answers_info_and_items() {
        let info = answer(&[3], &ITEMS, 0xAABBCCDD, &[16, 128]).expect("info");
        assert_eq!(info, [3, 2, 0, 0xDD, 0xCC, 0xBB, 0xAA, 16, 128]);
        let item = answer(&[2, 1, 0], &ITEMS, 0, &[]).expect("item");
        assert_eq!(item, b"\x02\x01\x00\x02range\0zrange\0");
        assert_eq!(answer(&[2, 9, 0], &ITEMS, 0, &[]), Some(vec![2]));
        assert_eq!(answer(&[2, 1], &ITEMS, 0, &[]), None);
        assert_eq!(answer(&[0], &ITEMS, 0, &[]), None);
    }
}
