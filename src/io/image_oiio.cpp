// Thin C++ shim over OpenImageIO with the C API of include/nerfcl/image.h.
#include <OpenImageIO/imageio.h>

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include "nerfcl/image.h"
#include "../core/quiet.h"

using namespace OIIO;

/* OIIO messages can span lines; errors here are one line. */
static std::string one_line(std::string s)
{
    for (auto &ch : s)
        if (ch == '\n' || ch == '\r')
            ch = ' ';
    while (!s.empty() && s.back() == ' ')
        s.pop_back();
    return s;
}

/* Some decoders (libpng's default handler) print to stderr besides
 * reporting through OIIO; the error line of the standards is ours, so the
 * decoder's own output is silenced while a file is read.  Not in fuzzing
 * builds: there a crash inside the decoder must leave its report (libFuzzer
 * and the sanitizers write to fd 2), and a silenced one left CI with an exit
 * code and no line. */
namespace {
struct quiet_stderr { /* src/core/quiet.c: counted, so threads may overlap */
#ifndef NERFCL_FUZZ_BUILD
    quiet_stderr() { nc_quiet_stderr_begin(); }
    ~quiet_stderr() { nc_quiet_stderr_end(); }
#else
    quiet_stderr() {}
#endif
};
} // namespace

static nc_status read_image(const char *path, nc_image *out);

extern "C" nc_status nc_image_read(const char *path, nc_image *out)
{
    quiet_stderr q;
    return read_image(path, out);
}

static nc_status read_image(const char *path, nc_image *out)
{
    out->data = nullptr;
    /* values exactly as stored: no premultiplication of unassociated alpha */
    ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);
    auto in = ImageInput::open(path, &config);
    if (!in) {
        std::string e = one_line(OIIO::geterror());
        return nc_set_error(NC_ERR_IO, "%s: cannot open image (%s)", path,
                            e.empty() ? "unreadable or missing" : e.c_str());
    }
    const ImageSpec &spec = in->spec();
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0 || spec.nchannels > 4 ||
        (size_t)spec.width * spec.height > NC_IMAGE_MAX_PIXELS) {
        in->close();
        return nc_set_error(NC_ERR_PARSE, "%s: unsupported image (%dx%d, %d channels; at most 4 channels and %zu "
                            "Mpixel are read)", path, spec.width, spec.height, spec.nchannels,
                            NC_IMAGE_MAX_PIXELS >> 20);
    }
    size_t n = (size_t)spec.width * spec.height * spec.nchannels;
    float *data = (float *)std::malloc(n * sizeof(float));
    if (!data) {
        in->close();
        return nc_set_error(NC_ERR_NOMEM, "%s: cannot allocate %zu floats", path, n);
    }
    /* scanline files are read in their own format, a scanline range at
     * once, and converted here: read_image / read_scanlines convert through
     * a 64 MB buffer OpenImageIO 2.4 allocates per image (67123200 bytes
     * for a 200x200 PNG, in the file's format too), which costs nothing
     * while its pages stay untouched but 6 s of page faults a 100-image
     * scene under MALLOC_PERTURB_ (meson's tests set it).  The conversion
     * is OpenImageIO's own (convert_pixel_values), so the same floats;
     * tiled files and files with per-channel formats take the float read. */
    bool ok;
    std::string e;
    if (spec.tile_width == 0 && spec.channelformats.empty()) {
        void *raw = std::malloc(n * spec.format.size());
        ok = raw && in->read_native_scanlines(0, 0, spec.y, spec.y + spec.height, spec.z, 0, spec.nchannels, raw);
        e = !raw ? "cannot allocate the file's pixels" : one_line(in->geterror());
        if (ok && !convert_pixel_values(spec.format, raw, TypeDesc::FLOAT, data, (int)n))
            ok = false, e = std::string("cannot convert ") + spec.format.c_str() + " to float";
        std::free(raw);
    } else {
        ok = in->read_image(0, 0, 0, spec.nchannels, TypeDesc::FLOAT, data);
        e = one_line(in->geterror());
    }
    if (!ok) {
        in->close();
        std::free(data);
        return nc_set_error(NC_ERR_PARSE, "%s: cannot decode image (%s)", path, e.c_str());
    }
    in->close();
    out->w = spec.width;
    out->h = spec.height;
    out->c = spec.nchannels;
    out->data = data;
    return NC_OK;
}

extern "C" nc_status nc_image_write(const char *path, int w, int h, int c, const float *data)
{
    return nc_image_write_typed(path, w, h, c, data, NC_PIX_U8);
}

extern "C" nc_status nc_image_write_typed(const char *path, int w, int h, int c, const float *data,
                                          nc_pix_type type)
{
    /* "x.png.partial" is written as "x.png" would be: a file on its way into
     * place (temp, then rename) never has a name that looks finished */
    std::string fmt(path);
    const std::string suffix = ".partial";
    if (fmt.size() > suffix.size() && fmt.compare(fmt.size() - suffix.size(), suffix.size(), suffix) == 0)
        fmt.erase(fmt.size() - suffix.size());
    auto o = ImageOutput::create(fmt);
    if (!o)
        return nc_set_error(NC_ERR_IO, "%s: no image writer for this file name", path);
    ImageSpec spec(w, h, c, type == NC_PIX_F32 ? TypeDesc::FLOAT : type == NC_PIX_U16 ? TypeDesc::UINT16 : TypeDesc::UINT8);
    spec.attribute("oiio:UnassociatedAlpha", 1);
    if (!o->open(path, spec)) {
        std::string e = one_line(o->geterror());
        return nc_set_error(NC_ERR_IO, "%s: cannot write (%s)", path, e.c_str());
    }
    size_t n = (size_t)w * h * c;
    std::unique_ptr<float[]> clamped(new float[n]);
    for (size_t i = 0; i < n; i++) {
        float v = data[i];
        clamped[i] = type == NC_PIX_F32 ? v : v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
    }
    bool ok = o->write_image(TypeDesc::FLOAT, clamped.get());
    std::string e = ok ? "" : one_line(o->geterror());
    ok = o->close() && ok;
    if (!ok)
        return nc_set_error(NC_ERR_IO, "%s: write failed (%s)", path, e.c_str());
    return NC_OK;
}

extern "C" void nc_image_free(nc_image *img)
{
    std::free(img->data);
    img->data = nullptr;
}
