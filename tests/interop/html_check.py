#!/usr/bin/env python3
"""Renders an HTML report in headless Chromium at a given width and reports, as JSON on
stdout, whether anything overflows the page and whether every image loaded (tests/it/browser.rs).

Usage: html_check.py REPORT.html [WIDTH_PX] [--as-is]

The page forbids scripts (its Content-Security-Policy); the measuring copy's policy is widened
by exactly `script-src 'unsafe-inline'` so that the check can run, images and styles staying as
the page allows them. With `--as-is` the policy is left alone: the check's script must then be
blocked, and the result is `{"scripts_blocked": true}` when it was.

A copy of the page gets a script that runs after load: it measures the page's scroll width
against the viewport, lists elements whose right edge passes the viewport (outside a
horizontally scrolling container such as <pre>), and checks every <img> decoded (complete,
natural width > 0). Chromium (`$ALC_CHROMIUM`, else `chromium`) prints the DOM after its
virtual time budget; the result is read back from it.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

CHECK = """
<script>
window.addEventListener('load', () => {
  const vw = document.documentElement.clientWidth;
  const over = [];
  for (const el of document.body.querySelectorAll('*')) {
    const r = el.getBoundingClientRect();
    if (r.right > vw + 0.5 && !el.closest('pre, .scroll')) over.push(el.tagName.toLowerCase() + ' right=' + Math.round(r.right) + ' ' + (el.textContent || '').slice(0, 40));
  }
  const images = [...document.images].map(i => ({alt: i.alt, ok: i.complete && i.naturalWidth > 0, natural_width: i.naturalWidth, shown_width: Math.round(i.getBoundingClientRect().width)}));
  const out = {viewport: vw, scroll_width: document.documentElement.scrollWidth, overflowing: over.slice(0, 20), images: images};
  const pre = document.createElement('pre');
  pre.id = 'alc-check';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>
"""


def main():
    args = [a for a in sys.argv[1:] if a != "--as-is"]
    as_is = "--as-is" in sys.argv[1:]
    page, width = args[0], int(args[1]) if len(args) > 1 else 1280
    chromium = os.environ.get("ALC_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not chromium:
        sys.exit("no chromium: install Debian's `chromium` (bash scripts/setup.sh does) or set ALC_CHROMIUM")
    html = open(page, encoding="utf-8").read()
    if not as_is:
        html = html.replace("default-src 'none';", "default-src 'none'; script-src 'unsafe-inline';", 1)
    # The copy sits beside the page, so its relative links (plots/…) resolve as the page's.
    copy = os.path.join(os.path.dirname(os.path.abspath(page)), ".alc-check-" + os.path.basename(page))
    with tempfile.TemporaryDirectory() as tmp:
        with open(copy, "w", encoding="utf-8") as f:
            f.write(html.replace("</body>", CHECK + "</body>"))
        cmd = [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--hide-scrollbars", "--allow-file-access-from-files", f"--user-data-dir={tmp}/profile", f"--window-size={width},1000", "--virtual-time-budget=15000", "--dump-dom", "file://" + copy]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
        finally:
            os.remove(copy)
    m = re.search(r'<pre id="alc-check">(.*?)</pre>', out.stdout, re.S)
    if as_is:
        print(json.dumps({"scripts_blocked": m is None and "</body>" in out.stdout}))
        return
    if not m:
        sys.exit(f"chromium gave no result (exit {out.returncode}):\n{out.stderr[-2000:]}")
    result = json.loads(m.group(1).replace("&quot;", '"').replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
