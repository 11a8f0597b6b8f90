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
                 'div.highlight pre, .output pre, .pst-scrollable-table-container, .table-wrapper';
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
