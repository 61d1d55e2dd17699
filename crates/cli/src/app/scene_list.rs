//! Parsing scene selections such as `100,101,120-125`.

/// Parses a comma-separated list of scene ids and inclusive ranges; duplicates are dropped, order kept.
pub fn parse_scene_list(s: &str) -> Result<Vec<u32>, String> {
    let mut out: Vec<u32> = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let num = |t: &str| {
            t.trim()
                .parse::<u32>()
                .map_err(|_| format!("bad scene id {t:?} in {s:?}"))
        };
        let ids: Vec<u32> = match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(format!("empty range {part:?} in {s:?}"));
                }
                (a..=b).collect()
            }
            None => vec![num(part)?],
        };
        for id in ids {
            if !out.contains(&id) {
                out.push(id);
            }
        }
    }
    if out.is_empty() {
        return Err(format!("no scene in {s:?}"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges() {
        assert_eq!(
            parse_scene_list("100,101,120-123").unwrap(),
            vec![100, 101, 120, 121, 122, 123]
        );
        assert_eq!(parse_scene_list("5, 5,4-5").unwrap(), vec![5, 4]);
        assert!(parse_scene_list("9-3").unwrap_err().contains("empty range"));
        assert!(parse_scene_list("12,x")
            .unwrap_err()
            .contains("bad scene id \"x\""));
        assert!(parse_scene_list("").is_err());
    }
}
