//! `index.html`: the report as one page, self-contained (relative links only, no fonts, scripts or
//! styles from the network) and laid out for a laptop screen. It holds every figure with its
//! table (the text of report.md), then an index of the runs with links to each run's config,
//! summary and logs, and each finetuned policy's rollout videos inline.
//!
//! A sweep of thousands of runs would put tens of thousands of videos on the page: the first
//! [`OPEN_RUNS`] runs show theirs; the others' are folded away and load when played.

use super::*;
use std::collections::BTreeMap;

/// Runs whose videos are shown (and loaded) when the page opens.
pub const OPEN_RUNS: usize = 12;

const STYLE: &str = "\
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',sans-serif;margin:0;\
color:#1d2330;background:#fff;line-height:1.45}\
main{max-width:1280px;margin:0 auto;padding:16px 24px 48px}\
nav{position:sticky;top:0;background:#f5f6f8;border-bottom:1px solid #dde1e6;padding:8px 24px;\
font-size:14px;z-index:1}nav a{margin-right:16px}\
a{color:#1f5fbf}h1{font-size:26px;margin:8px 0}h2{font-size:19px;margin:28px 0 8px}\
.figures{display:grid;grid-template-columns:repeat(auto-fill,minmax(560px,1fr));gap:20px}\
figure{margin:0;border:1px solid #e3e6ea;border-radius:6px;padding:10px;background:#fff}\
figure img{width:100%;height:auto;display:block}figcaption{font-size:13px;color:#555;margin-top:6px}\
table{border-collapse:collapse;font-size:13px;margin:6px 0 12px;overflow-x:auto;display:block}\
th,td{border:1px solid #e3e6ea;padding:3px 8px;text-align:right;white-space:nowrap}\
th:first-child,td:first-child{text-align:left}th{background:#f5f6f8}\
.videos{display:flex;flex-wrap:wrap;gap:10px;margin:6px 0 14px}\
.clip{font-size:11px;color:#555;width:168px;word-break:break-all}\
.clip video{width:168px;height:168px;image-rendering:pixelated;background:#000;display:block}\
.success{border-top:4px solid #2e8b57}.failure{border-top:4px solid #c0392b}\
details{margin:4px 0 10px}summary{cursor:pointer;font-weight:600}.intro{grid-column:1/-1}";

/// Text for HTML: `&`, `<`, `>` and quotes escaped.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `target` as a relative URL from directory `from`, percent-encoding what a URL would misread.
pub(super) fn relative_url(from: &Path, target: &Path) -> String {
    let (from, target) = (absolute(from), absolute(target));
    let common = from
        .components()
        .zip(target.components())
        .take_while(|(a, b)| a == b)
        .count();
    let ups = from.components().count() - common;
    let rest = target.components().skip(common);
    let parts: Vec<String> = std::iter::repeat_n("..".to_string(), ups)
        .chain(rest.map(|c| c.as_os_str().to_string_lossy().into_owned()))
        .collect();
    let url = parts.join("/");
    let mut out = String::with_capacity(url.len());
    for c in url.chars() {
        match c {
            '%' | '#' | '?' | '&' | ' ' | '"' | '<' | '>' => {
                out.push_str(&format!("%{:02X}", c as u32))
            }
            _ => out.push(c),
        }
    }
    out
}

fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or(path.to_path_buf())
    })
}

/// report.md's text as HTML: headings, paragraphs and tables; a heading that names a figure
/// (`## Title (`stem.png`)`) gets the figure, with a link to its SVG.
fn markdown_html(markdown: &str) -> String {
    let mut out = String::new();
    let mut table: Vec<Vec<String>> = Vec::new();
    let flush = |table: &mut Vec<Vec<String>>, out: &mut String| {
        if table.is_empty() {
            return;
        }
        out.push_str("<table>");
        for (i, row) in table.iter().enumerate() {
            let cell = if i == 0 { "th" } else { "td" };
            out.push_str("<tr>");
            for c in row {
                let _ = write!(out, "<{cell}>{}</{cell}>", escape(c));
            }
            out.push_str("</tr>");
        }
        out.push_str("</table>\n");
        table.clear();
    };
    let mut open_figure = false;
    for line in markdown.lines() {
        let line = line.trim();
        if line.starts_with('|') {
            let cells: Vec<String> = line
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect();
            if !cells.iter().all(|c| c.chars().all(|ch| ch == '-')) {
                table.push(cells);
            }
            continue;
        }
        flush(&mut table, &mut out);
        if let Some(title) = line.strip_prefix("## ") {
            if open_figure {
                out.push_str("</figure>\n");
            }
            let stem = title
                .split("(`")
                .nth(1)
                .and_then(|rest| rest.strip_suffix(".png`)"));
            let name = title.split(" (`").next().unwrap_or(title);
            out.push_str("<figure>");
            let id: String = (name.chars())
                .map(|c| if c.is_alphanumeric() { c } else { '-' })
                .collect();
            let _ = write!(out, "<h2 id=\"{}\">{}</h2>", escape(&id), escape(name));
            if let Some(stem) = stem {
                let stem = escape(stem);
                let _ = write!(
                    out,
                    "<img src=\"{stem}.png\" alt=\"{}\"><figcaption>{stem}.png · \
                     <a href=\"{stem}.svg\">SVG</a></figcaption>",
                    escape(name)
                );
            }
            open_figure = true;
        } else if line.starts_with("# ") {
            continue;
        } else if !line.is_empty() {
            // Text before the first figure spans the whole grid.
            let class = if open_figure { "" } else { " class=\"intro\"" };
            let _ = write!(out, "<p{class}>{}</p>", escape(&line.replace('`', "")));
        }
    }
    flush(&mut table, &mut out);
    if open_figure {
        out.push_str("</figure>\n");
    }
    out
}

/// One run's line in the index and its policies' videos.
fn run_section(
    out_dir: &Path,
    sweep_dir: &Path,
    facts: &RunFacts,
    records: &[&Record],
    open: bool,
) -> String {
    let run = crate::sweep::run_dir(sweep_dir, &facts.id);
    let link = |file: &str| relative_url(out_dir, &run.join(file));
    let mut axes = vec![
        format!("{} pretraining episodes", facts.pretrain_episodes),
        format!("{} finetuning episodes", facts.finetune_episodes),
        format!("context {}", facts.context),
        format!("n-step {}", facts.nstep),
    ];
    if facts.pretrain_steps > 0 {
        axes.push(format!("{} pretraining steps", facts.pretrain_steps));
    }
    axes.extend(facts.set.iter().map(|(k, v)| format!("{k}={v}")));
    let mut by_representation: BTreeMap<&str, Vec<&Record>> = BTreeMap::new();
    for r in records {
        by_representation
            .entry(&r.representation)
            .or_default()
            .push(r);
    }
    let success: Vec<String> = by_representation
        .iter()
        .map(|(name, rs)| {
            let rates: Vec<f64> = rs.iter().map(|r| r.success).collect();
            let (mean, stderr) = crate::run::mean_and_stderr(&rates);
            format!("{name} {mean:.2} ± {stderr:.2}")
        })
        .collect();
    let mut html = format!(
        "<details id=\"run-{id}\"{open}><summary>{id}</summary><p>{base} · {env} · {axes}<br>\
         success: {success}<br><a href=\"{config}\">config.yaml</a> · \
         <a href=\"{summary}\">summary.json</a> · <a href=\"{finetune}\">finetuning logs</a> \
         (train.csv, val.csv, eval.csv; TensorBoard: <code>tensorboard --logdir {run}</code>)</p>",
        id = escape(&facts.id),
        open = if open { " open" } else { "" },
        base = escape(&facts.base),
        env = escape(&facts.env),
        axes = escape(&axes.join(", ")),
        success = escape(&success.join(" · ")),
        config = link("config.yaml"),
        summary = link("summary.json"),
        finetune = link("finetune"),
        run = escape(&run.display().to_string()),
    );
    let preload = if open { "metadata" } else { "none" };
    html.push_str("<div class=\"videos\">");
    for r in records {
        let policy = run
            .join("finetune")
            .join(&r.representation)
            .join(format!("seed-{}", r.seed.seed_index));
        for video in &r.seed.videos {
            let outcome = if video.ends_with("-success.mp4") {
                "success"
            } else {
                "failure"
            };
            let _ = write!(
                html,
                "<div class=\"clip {outcome}\"><video src=\"{src}\" muted loop controls \
                 preload=\"{preload}\" playsinline></video>{name} seed {seed}: {outcome}</div>",
                src = relative_url(out_dir, &policy.join(video)),
                name = escape(&r.representation),
                seed = r.seed.seed_index,
            );
        }
    }
    html.push_str("</div></details>\n");
    html
}

/// The page's HTML.
pub(super) fn index_html(
    out_dir: &Path,
    sweep_dir: &Path,
    runs: &[RunFacts],
    records: &[Record],
    markdown: &str,
) -> String {
    let name = sweep_dir.file_name().unwrap_or_default().to_string_lossy();
    let mut html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>idx report: {name}</title><style>{STYLE}</style></head><body>\
         <nav><a href=\"#figures\">Figures</a><a href=\"#runs\">Runs</a>\
         <a href=\"results.csv\">results.csv</a><a href=\"report.md\">report.md</a></nav><main>\
         <h1>Sweep report: {name}</h1>",
        name = escape(&name)
    );
    html.push_str("<section id=\"figures\" class=\"figures\">");
    html.push_str(&markdown_html(markdown));
    html.push_str("</section>");
    let finished: Vec<&RunFacts> = runs
        .iter()
        .filter(|f| records.iter().any(|r| r.facts.id == f.id))
        .collect();
    let _ = write!(
        html,
        "<section id=\"runs\"><h2>Runs ({} finished of {})</h2><p>Each run's finetuned policies, \
         with videos of their first successful and failed rollouts (eval.videos). \
         <code>tensorboard --logdir {}</code> shows every stage's curves.</p>",
        finished.len(),
        runs.len(),
        escape(&sweep_dir.display().to_string())
    );
    for (i, facts) in finished.iter().enumerate() {
        let own: Vec<&Record> = records.iter().filter(|r| r.facts.id == facts.id).collect();
        html.push_str(&run_section(out_dir, sweep_dir, facts, &own, i < OPEN_RUNS));
    }
    html.push_str("</section></main></body></html>\n");
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_urls_climb_and_encode() {
        let tmp = tempfile::tempdir().unwrap();
        let report = tmp.path().join("sweep/report");
        let video = tmp.path().join("sweep/runs/a b#1/v.mp4");
        std::fs::create_dir_all(&report).unwrap();
        assert_eq!(relative_url(&report, &video), "../runs/a%20b%231/v.mp4");
    }

    #[test]
    fn a_figure_heading_gets_its_image_and_the_table_its_cells() {
        let html = markdown_html(
            "# T\n\n## Success (`fig1_success.png`)\n\nrows\n\n| | a |\n|---|---|\n| id | 0.5 ± 0.1 (2) |\n",
        );
        assert!(html.contains("<img src=\"fig1_success.png\""), "{html}");
        assert!(html.contains("<td>0.5 ± 0.1 (2)</td>"), "{html}");
        assert!(!html.contains("---"), "{html}");
    }
}
