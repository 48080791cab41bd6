"""LZString's `compressToBase64` format, decoded: what Leap Motion's recorder
(`leapjs-playback`) writes.

The format (lz-string 1.x) is an LZW stream of variable-width codes, packed into 6-bit base64
digits, most significant bit of each digit first, and each code read least significant bit first.
The dictionary starts with three control codes: 0 (an 8-bit literal follows), 1 (a 16-bit literal
follows), 2 (end of stream). Each literal gets the next dictionary code; after every code read,
the previous entry extended by the first character of the current one is added. The code width
starts at 2 bits (the first code), then 3, and grows by one each time the dictionary reaches the
next power of two. Characters are UTF-16 code units.
"""

_BASE64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/="
_DIGIT = {c: i for i, c in enumerate(_BASE64)}


class LZStringError(ValueError):
    """The input is not a `compressToBase64` stream (a bad digit, a bad code, or cut short)."""


class _Bits:
    """Reads bits from the base64 digits, 6 per digit, most significant first."""

    def __init__(self, text):
        self.text = text
        self.index = 0
        self.value = 0
        self.mask = 0

    def read(self, count):
        """`count` bits as an integer, the first bit read being the least significant."""
        out = 0
        for bit in range(count):
            if self.mask == 0:
                if self.index >= len(self.text):
                    raise LZStringError("the stream ends without its end code (the input is cut "
                                        "short)")
                char = self.text[self.index]
                if char not in _DIGIT:
                    raise LZStringError("character %r at %d is not a base64 digit"
                                        % (char, self.index))
                self.value = _DIGIT[char]
                self.index += 1
                self.mask = 32
            if self.value & self.mask:
                out |= 1 << bit
            self.mask >>= 1
        return out


def decompress_from_base64(text):
    """The string that lz-string's `compressToBase64` turned into `text` (whitespace ignored).
    Raises LZStringError on input that is not such a stream."""
    text = "".join(text.split())
    if not text:
        return ""
    bits = _Bits(text)
    dictionary = [None, None, None]   # codes 0, 1, 2 are the control codes
    width = 2
    out = []
    previous = None
    while True:
        code = bits.read(width)
        if code == 2:
            break
        if code in (0, 1):
            dictionary.append(chr(bits.read(8 if code == 0 else 16)))
            code = len(dictionary) - 1
            if previous is None:
                out.append(dictionary[code])
                previous = dictionary[code]
                width = 3
                continue
            if len(dictionary) >= 1 << width:
                width += 1
        if code < len(dictionary) and dictionary[code] is not None:
            entry = dictionary[code]
        elif code == len(dictionary) and previous is not None:
            entry = previous + previous[0]
        else:
            raise LZStringError("code %d is not in the dictionary (the input is corrupt)" % code)
        out.append(entry)
        dictionary.append(previous + entry[0])
        previous = entry
        if len(dictionary) >= 1 << width:
            width += 1
    joined = "".join(out)
    return joined.encode("utf-16", "surrogatepass").decode("utf-16")
