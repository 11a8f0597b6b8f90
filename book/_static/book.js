// The book is light only (see book.css, "one colour scheme"): pin the
// pydata-sphinx-theme mode before its own script reads it, so a reader's
// stored "dark" or "auto" (or an OS dark preference) never applies.
(function () {
  try {
    localStorage.setItem("mode", "light");
    localStorage.setItem("theme", "light");
  } catch (e) { /* storage may be unavailable on file:// in some browsers */ }
  document.documentElement.dataset.mode = "light";
  document.documentElement.dataset.theme = "light";
})();

// A scrollbar that does not hide (book.css, "scroll cue"). Phones draw
// overlay scrollbars that show only while a finger moves the box, so a wide
// display equation or code block looked merely cut. Every box that scrolls
// sideways gets the class lqr-scrolls: book.css then draws a track and a
// thumb under it (CSS backgrounds, so they stay put on every browser), sized
// and moved from these two custom properties as the box scrolls.
(function () {
  var SELECTOR = 'div.math mjx-container[display="true"], div.cell_input pre, div.cell_output pre, ' +
                 'div.highlight pre, .output pre, .pst-scrollable-table-container, .table-wrapper, ' +
                 'mjx-container.lqr-wide-inline';
  function update(el) {
    var over = el.scrollWidth - el.clientWidth;
    if (over > 1) {
      el.classList.add("lqr-scrolls");
      el.style.setProperty("--lqr-thumb-w", (100 * el.clientWidth / el.scrollWidth).toFixed(2) + "%");
      el.style.setProperty("--lqr-thumb-x", (100 * el.scrollLeft / over).toFixed(2) + "%");
    } else if (el.classList.contains("lqr-scrolls")) {
      el.classList.remove("lqr-scrolls");
    }
  }
  function all() {
    // first the boxes that book.js makes (wide inline formulas, figures that bleed)
    if (window.lqrInlineMath) window.lqrInlineMath();
    if (window.lqrFigures) window.lqrFigures();
    document.querySelectorAll(SELECTOR).forEach(function (el) {
      if (!el.dataset.lqrCue) {
        el.dataset.lqrCue = "1";
        el.addEventListener("scroll", function () { update(el); }, {passive: true});
      }
      update(el);
    });
  }
  function start() {
    all();
    if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
      MathJax.startup.promise.then(all);
    } else {
      // MathJax loads after this script: check again once it has typeset
      var tries = 0, timer = setInterval(function () {
        tries += 1;
        if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
          clearInterval(timer);
          MathJax.startup.promise.then(all);
        } else if (tries > 100) {
          clearInterval(timer);
        }
      }, 100);
    }
    window.addEventListener("resize", all);
    window.addEventListener("load", all);
    // a dropdown or "show code" opened: its boxes now have a width
    document.addEventListener("toggle", function () { setTimeout(all, 0); }, true);
    document.addEventListener("click", function () { setTimeout(all, 50); }, true);
    window.lqrScrollCues = all;
  }
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();

// Inline formulas on a narrow screen (book.css, "narrow screens"). MathJax 3
// cannot break an inline formula, so one wider than its line's block (on a
// 390-px phone: a long product of matrices in a sentence) would stick out of
// the text column and be cut. Such a formula gets the class lqr-wide-inline:
// book.css makes it a box as wide as the column that scrolls sideways, with
// the same shadow cue and scrollbar as display math. And a formula never
// starts or ends a line apart from the punctuation that hugs it: "), G >= R"
// no longer begins a line with ")," (the formula and the bracket or comma
// are wrapped together in a span that does not break).
(function () {
  var HUG_AFTER = /^[)\]}.,;:!?\u2019\u201d]+/, HUG_BEFORE = /[(\[{\u2018\u201c]+$/;
  function blockOf(el) {
    for (var p = el.parentElement; p; p = p.parentElement) {
      var d = getComputedStyle(p).display;
      if (d !== "inline" && d !== "contents") return p;
    }
    return document.body;
  }
  function innerWidth(el) {
    var s = getComputedStyle(el);
    return el.clientWidth - parseFloat(s.paddingLeft) - parseFloat(s.paddingRight);
  }
  function hug(c) {
    if (c.dataset.lqrHug) return;
    c.dataset.lqrHug = "1";
    var next = c.nextSibling, prev = c.previousSibling;
    var after = next && next.nodeType === 3 && HUG_AFTER.exec(next.nodeValue);
    var before = prev && prev.nodeType === 3 && HUG_BEFORE.exec(prev.nodeValue);
    if (!after && !before) return;
    var span = document.createElement("span");
    span.className = "lqr-nobr";
    c.parentNode.insertBefore(span, c);
    if (before) {
      prev.nodeValue = prev.nodeValue.slice(0, prev.nodeValue.length - before[0].length);
      span.appendChild(document.createTextNode(before[0]));
    }
    span.appendChild(c);
    if (after) {
      next.nodeValue = next.nodeValue.slice(after[0].length);
      span.appendChild(document.createTextNode(after[0]));
    }
  }
  function inline() {
    document.querySelectorAll('mjx-container:not([display="true"])').forEach(function (c) {
      if (c.closest("div.math, pre, .search, #search-results")) return;
      hug(c);
      var room = innerWidth(blockOf(c.parentElement.classList.contains("lqr-nobr") ? c.parentElement : c));
      if (c.classList.contains("lqr-wide-inline")) {
        if (c.scrollWidth <= room + 1) c.classList.remove("lqr-wide-inline", "lqr-scrolls");
      } else if (c.getBoundingClientRect().width > room + 1) {
        c.classList.add("lqr-wide-inline");
      }
    });
  }
  // run by the scroll-cue code above (on load, resize, MathJax ready, a dropdown opened)
  window.lqrInlineMath = inline;
})();

// Figures on a phone. The SVG figures are 4.8 in wide plus the margin that
// matplotlib's tight bounding box adds (354-388 pt); in a 358-px text column
// they were shrunk, and their sub- and superscripts (tick exponents, label
// subscripts: 0.7 of 11.5 pt) fell below 8 px. A figure that would be shrunk
// on a narrow screen takes the whole width of the screen instead (its box
// reaches out to the window's edges; nothing wider than the window).
(function () {
  function figures() {
    var vw = document.documentElement.clientWidth;
    document.querySelectorAll("main img").forEach(function (img) {
      var box = img.parentElement;
      while (box && box.parentElement && getComputedStyle(box).display.indexOf("inline") === 0) box = box.parentElement;
      img.classList.remove("lqr-bleed");
      img.style.removeProperty("margin-left");
      img.style.removeProperty("max-width");
      if (vw >= 720 || !img.naturalWidth || !box) return;
      var room = box.getBoundingClientRect();
      var s = getComputedStyle(box);
      var left = room.left + parseFloat(s.paddingLeft) + parseFloat(s.borderLeftWidth);
      var width = box.clientWidth - parseFloat(s.paddingLeft) - parseFloat(s.paddingRight);
      if (img.naturalWidth <= width + 1 || left < 0) return;
      img.classList.add("lqr-bleed");
      img.style.marginLeft = (-left) + "px";
      img.style.maxWidth = vw + "px";
    });
  }
  window.lqrFigures = figures;
})();

// Search results: Sphinx builds each excerpt from the page's HTML text, where
// the math is still TeX between \( and \) (MathJax typesets it only on the
// page), so an excerpt read "the \(n\) states". On the search page this loads
// the book's own MathJax (the page has no math of its own) and typesets each
// excerpt as it is added; a formula cut in half at the excerpt's edge is
// dropped for an ellipsis.
(function () {
  if (!/\/search\.html$/.test(location.pathname)) return;
  var me = document.currentScript && document.currentScript.src;
  function tidy(p) {
    var t = p.textContent;
    var fixed = t.replace(/\\\[/g, "\\(").replace(/\\\]/g, "\\)");
    // an opening \( with no closing one (cut at the end), a closing one with no opening (cut at the start)
    fixed = fixed.replace(/\\\((?![\s\S]*?\\\))[\s\S]*$/, "\u2026").replace(/^(?:(?!\\\()[\s\S])*?\\\)/, "\u2026");
    // a highlighted search term inside a formula would split its TeX: the excerpt becomes plain text
    if (/\\\(/.test(fixed) || fixed !== t) p.textContent = fixed;
    return /\\\(/.test(fixed);
  }
  var pending = [];
  function typeset() {
    if (!(window.MathJax && MathJax.typesetPromise) || !pending.length) return;
    var els = pending.splice(0);
    MathJax.typesetPromise(els).catch(function () { /* a bad fragment stays as text */ });
  }
  function load() {
    if (window.MathJax || !me) return;
    window.MathJax = {startup: {typeset: false, ready: function () {
      MathJax.startup.defaultReady();
      MathJax.startup.promise.then(typeset);
    }}};
    var s = document.createElement("script");
    s.src = me.replace(/book\.js(\?.*)?$/, "mathjax/tex-chtml.js");
    s.async = true;
    document.head.appendChild(s);
  }
  function watch() {
    var root = document.getElementById("search-results") || document.body;
    new MutationObserver(function (records) {
      records.forEach(function (r) {
        r.addedNodes.forEach(function (n) {
          if (n.nodeType !== 1) return;
          var ps = n.matches && n.matches("p.context") ? [n] : [].slice.call(n.querySelectorAll ? n.querySelectorAll("p.context") : []);
          ps.forEach(function (p) { if (!p.dataset.lqrMath && tidy(p)) { p.dataset.lqrMath = "1"; pending.push(p); } });
        });
      });
      if (pending.length) { load(); typeset(); }
    }).observe(root, {childList: true, subtree: true});
  }
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", watch);
  } else {
    watch();
  }
})();
