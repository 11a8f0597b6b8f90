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
