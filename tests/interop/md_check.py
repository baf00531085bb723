#!/usr/bin/env python3
"""Reads a Markdown document with a third-party CommonMark parser (markdown-it-py, tables and
strikethrough on, raw HTML passed through and every link target allowed, as the permissive
renderers do) and reports what it
would become: raw HTML it would pass to the page, every link and image target, each table's
header and row cell counts, and the rendered HTML.

Usage: md_check.py DOC.md   (prints one JSON object)
"""

import json
import sys

from markdown_it import MarkdownIt


def main():
    text = open(sys.argv[1], encoding="utf-8").read()
    md = MarkdownIt("commonmark", {"html": True}).enable(["table", "strikethrough"])
    md.validateLink = lambda url: True  # markdown-it drops `javascript:` links; others do not
    tokens = md.parse(text)
    raw_html, links, images, tables = [], [], [], []
    row = None

    def walk(ts):
        nonlocal row
        for t in ts:
            if t.type in ("html_block", "html_inline"):
                raw_html.append(t.content)
            elif t.type == "link_open":
                links.append(t.attrGet("href"))
            elif t.type == "image":
                images.append(t.attrGet("src"))
            elif t.type == "table_open":
                tables.append([])
            elif t.type == "tr_open":
                row = 0
            elif t.type in ("th_open", "td_open"):
                row += 1
            elif t.type == "tr_close":
                tables[-1].append(row)
            if t.children:
                walk(t.children)

    walk(tokens)
    print(json.dumps({"raw_html": raw_html, "links": links, "images": images, "tables": tables, "html": md.render(text)}))


if __name__ == "__main__":
    main()
